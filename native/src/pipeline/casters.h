// Stage 8 in the pipeline: a shadow caster per view from its layers (relight/caster.h), written to
// out/casters/<view>.ply by decompose and rebuilt, identically, by relight (so the caster always
// matches the layers it came from). The layers are not changed: the thesis moves the pixels of
// removed clusters to light, but on the courtyard those are mostly real thin shadows (poles, slats;
// shadow F1 0.912 -> 0.907, LMSE 0.0124 -> 0.0130 when moved), and relight's delta visibility
// (pipeline/relight.h) keeps a shadow the caster does not hold where it was.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "core/progress.h"
#include "geometry/raytracer.h"
#include "intrinsic/layers.h"
#include "io/scene.h"
#include "relight/caster.h"

namespace sunshift {

// The view's caster from its layers: shadow = label shadow ∨ v_sun < τ_s.
ViewCaster BuildCasterFromLayers(const View& view, const PixelLighting& geometry, const IntrinsicLayers& layers,
                                 const RayTracer& proxy, const Eigen::Vector3d& sun_direction, const Eigen::Vector3d& up,
                                 const CasterOptions& options = {});

nlohmann::json CasterCountsJson(const CasterCounts& counts);

// Stage 8's minimum cluster size for the view (CasterOptions::min_cluster_pixels, capped for small images).
int MinClusterPixels(const Camera& camera, const CasterOptions& options = {});

// The fusion's view of a relight sheet and its layers (FusionView; both must outlive it).
FusionView FusionViewOf(const PixelLighting& geometry, const ViewCaster& sheet, const Image& visibility,
                        const Camera& camera);

// The caster relight uses for a view: stage 8's sheet less the triangles whose shadow the proxy
// itself casts as photographed (CasterWhereProxyDisagrees with the view's lit-ray crossings).
ViewCaster RelightSheet(const ViewCaster& caster, const PixelLighting& geometry, const RayTracer& proxy,
                        const Eigen::Vector3d& sun_direction);

// Decompose's stage 8: reads each view's out/layers/<view>.exr back, builds its caster and writes
// out/casters/<view>.ply (none for a view without cast shadows), then fuses the views' relight
// sheets into one caster (FuseCasters) and writes it with its stamp (WriteFusedCaster), so that a
// relight session loads it instead of fusing again. sun_direction and up must be what relight
// reads back from lighting.json (unit vectors). Returns {"views": per-view counts, "fused": ...}
// for lighting.json.
nlohmann::json BuildAndWriteCasters(const Scene& scene, const RayTracer& proxy, const std::vector<PixelLighting>& pixels,
                                    const Eigen::Vector3d& sun_direction, const Eigen::Vector3d& up,
                                    const std::string& out_dir, const CasterOptions& options, const Progress& progress,
                                    const FusionOptions& fusion = {});

// --- The fused caster on disk: out/casters/fused.ply and its stamp out/casters/fused.json ---------
// The stamp holds a fingerprint (farmhash Fingerprint64) of everything the fusion reads: the
// bytes of every view's out/layers/<view>.exr, the views' names and cameras, the proxy's vertices
// and triangles, the photographed sun and up, the caster, fusion and relight-sheet options and a
// format version; a fingerprint of the fused mesh itself; and each layers file's own fingerprint.
// A relight session uses the file only when both match (the inputs are the ones it would fuse, and
// the PLY is the one written); anything else — no stamp, another decompose's layers, another proxy
// or scene (--scene), an edited or truncated PLY — and it fuses again from the layers.

// view name → Fingerprint64 of the bytes of its layers file.
using LayersFingerprints = std::map<std::string, uint64_t>;
// Reads every view's layers_dir/<view>.exr (a missing file fingerprints as empty).
LayersFingerprints FingerprintLayersFiles(const Scene& scene, const std::string& layers_dir);
// The layers fingerprints of out_dir's stamp when no view's layers file changed since the stamp
// was written: each is a regular file on the stamp's device whose status-change time (ctime) is
// before the stamp's. Any write, truncation, rename or replacement of a file sets its ctime to the
// current time, and no user call can set it back, so the stamp's fingerprints are then the files'
// without reading them (a session open used to read every layers file only to fingerprint it).
// Empty otherwise (no stamp, one without "layers", a file changed, copied or restored since): read
// them. A file changed while decompose itself ran is not guarded against.
LayersFingerprints StampedLayersFingerprints(const Scene& scene, const std::string& out_dir);
// StampedLayersFingerprints, or FingerprintLayersFiles of out_dir/layers when that is empty.
LayersFingerprints CurrentLayersFingerprints(const Scene& scene, const std::string& out_dir);
// The stamp's fingerprint of the inputs, with the layers files' from `layers` (every view's).
// `fusion`: the options the fusion runs with (its lit_vote enters only when not kThreshold, so
// stamps written before the option existed stay valid).
std::string FusedCasterFingerprint(const Scene& scene, const Eigen::Vector3d& sun_direction, const Eigen::Vector3d& up,
                                   const LayersFingerprints& layers, const FusionOptions& fusion = {});
// Writes fused.ply (none when the mesh is empty: a PLY cannot be) and fused.json, atomically.
void WriteFusedCaster(const std::string& out_dir, const Mesh& fused, const FusionCounts& counts,
                      const std::string& fingerprint, const LayersFingerprints& layers);
// The stored fused caster if its stamp matches `fingerprint` and the PLY its own; nullptr
// otherwise (missing, stale, unreadable), with the reason in *why_not. Never throws for a bad
// cache: the caller fuses again.
std::shared_ptr<const Mesh> ReadFusedCaster(const std::string& out_dir, const std::string& fingerprint,
                                            FusionCounts* counts, std::string* why_not);

}  // namespace sunshift
