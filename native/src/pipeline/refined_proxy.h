// The refined proxy of one decompose run (geometry/proxy_refine.h, `decompose --refine-proxy`):
// decompose writes it to out/proxy_refined.ply and records it in lighting.json's "proxy_refine";
// relight and eval swap it in for the scene's proxy, so every stage and every later step sees the
// same mesh. The scene's own proxy file is never modified.
#pragma once

#include <nlohmann/json.hpp>
#include <string>

#include "geometry/proxy_carve.h"
#include "geometry/proxy_refine.h"
#include "geometry/silhouette_evidence.h"
#include "geometry/view_maps.h"
#include "io/scene.h"

namespace sunshift {

inline constexpr const char* kRefinedProxyFile = "proxy_refined.ply";
inline constexpr const char* kCarvedProxyFile = "proxy_carved.ply";

// Session 9's sun-ray carving between the first and the second pass (geometry/proxy_carve.h,
// `decompose --carve-proxy`).
struct ProxyCarveStageOptions {
  bool enabled = false;
  SunEvidenceOptions evidence;
  CarveOptions carve;
  // Oracle (bench/carve_oracle.py, `--carve-evidence gt`): one GT visibility image per view instead
  // of the first pass's final v; empty for the real carving.
  std::vector<Image> oracle_v;
  // Which free-space evidence carves (session 9, integrator; docs/labelling.md "Session 9: both
  // evidences"): the first pass's sun rays (geometry/proxy_carve.h), the camera rays of pixels that
  // see through a proxy blob (geometry/silhouette_evidence.h, from the photos alone), or both.
  bool sun_rays = true;
  bool camera_rays = false;
  SilhouetteEvidenceOptions silhouette;
  // A camera-ray segment is one pixel's ray; it is spread over camera_subpixel² rays across the
  // pixel's footprint (as the sun rays are) and each carries weight × camera_weight, so one
  // confident segment frees the voxels it crosses (camera_weight = min_free; the segments' precision
  // is 0.99 at level 2).
  int camera_subpixel = 3;
  double camera_weight = 2.0;
};

// Carves scene->proxy from each view's sun-ray evidence (`visibility[k]`: the first pass's final v
// of view k, empty for a view without labels; `maps[k]`: its view maps on scene->proxy, traced by
// `tracer`), writes out_dir/proxy_carved.ply atomically, replaces scene->proxy's vertices by the
// read-back mesh and returns the lighting.json record "proxy_carve". `input_fingerprint`: the scene
// file's own proxy (before any refinement), which relight and eval check.
nlohmann::json CarveSceneProxy(Scene* scene, const RayTracer& tracer, const std::vector<ViewMaps>& maps,
                               const std::vector<Image>& visibility, const ProxyCarveStageOptions& options,
                               const std::string& input_fingerprint, const std::string& out_dir);

// Appends each camera-ray segment of `rays` (SilhouetteFreeSegments; its view indexes `views`) as
// subpixel² rays from its camera centre across the pixel's footprint at its end, each with weight
// segment weight × `weight`. Segments without a valid view, with weight <= 0 or zero length are skipped.
void AppendCameraRaySubrays(const FreeSegments& rays, const std::vector<View>& views, int subpixel, double weight,
                            FreeSegments* out);

// Fingerprint64 (farmhash) of a mesh's positions and triangles, as the records hold it.
std::string MeshFingerprint(const Mesh& mesh);

// Refines scene->proxy from scene->views (images loaded), writes out_dir/proxy_refined.ply
// atomically, replaces scene->proxy by the refined mesh and returns the lighting.json record
// ({"ran": false} when options.enabled is false; the scene is then untouched).
nlohmann::json RefineSceneProxy(Scene* scene, const ProxyRefineOptions& options, const std::string& out_dir);

// Reads out_dir/lighting.json's "proxy_carve" record, else its "proxy_refine" record; where the one
// read says the proxy was carved (refined), checks it against scene->proxy (same triangles, the
// recorded fingerprint of the input proxy) and replaces scene->proxy's vertices by
// out_dir/proxy_carved.ply's (proxy_refined.ply's). No record (older outputs, the flags off): the
// scene is untouched. Throws Error naming the file for a bad record or a mismatching mesh.
void UseRecordedProxy(Scene* scene, const std::string& out_dir);

}  // namespace sunshift
