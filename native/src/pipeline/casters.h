// Stage 8 in the pipeline: a shadow caster per view from its layers (relight/caster.h), written to
// out/casters/<view>.ply by decompose and rebuilt, identically, by relight (so the caster always
// matches the layers it came from). The layers are not changed: the thesis moves the pixels of
// removed clusters to light, but on the courtyard those are mostly real thin shadows (poles, slats;
// shadow F1 0.912 -> 0.907, LMSE 0.0124 -> 0.0130 when moved), and relight's delta visibility
// (pipeline/relight.h) keeps a shadow the caster does not hold where it was.
#pragma once

#include <Eigen/Core>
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

// Decompose's stage 8: reads each view's out/layers/<view>.exr back, builds its caster and writes
// out/casters/<view>.ply (none for a view without cast shadows); returns the per-view counts for
// lighting.json.
nlohmann::json BuildAndWriteCasters(const Scene& scene, const RayTracer& proxy, const std::vector<PixelLighting>& pixels,
                                    const Eigen::Vector3d& up, const std::string& out_dir, const CasterOptions& options,
                                    const Progress& progress);

}  // namespace sunshift
