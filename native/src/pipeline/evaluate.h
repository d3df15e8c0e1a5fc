// `sunshift eval`: scores a decomposition (out/) against the scene's ground truth (gt/), per view
// and summarised, with the baselines of DESIGN.md beside every figure.
#pragma once

#include <nlohmann/json.hpp>
#include <string>

#include "core/progress.h"
#include "io/scene.h"

namespace sunshift {

// Methods scored beside each other. "sunshift" is out/layers (missing where decompose did not
// write the file), relit for each GT sun by the relight stage in memory (out/relit is not read);
// "identity" is the input image unchanged (as reflectance with flat shading, as a shadow-free
// visibility, and as the relit image); "proxy_only" is out/baselines/proxy_only through the same
// relight step; "gt_layers" is reported as "pending" until the GT relit layers exist.
struct EvaluateOptions {
  std::string out_dir;
  bool fused_casters = true;  // relight the method with one caster for all views (false: per view)
  // Relight the method's layers through the casters another decompose's layers give (its fused
  // caster and each view's caster shadow mask; empty: out_dir's own): separates what a labelling
  // change does to the layers from what it does to the casters (docs/casters.md).
  std::string casters_from = "";
};

// The report (format "sunshift-eval/1"); throws Error if the scene has no ground truth or a GT
// file is missing or of the wrong size.
nlohmann::json Evaluate(const Scene& scene, const EvaluateOptions& options,
                        const Progress& progress = Progress());

// A fixed-width table of the report's summary for people.
std::string FormatEvaluationTable(const nlohmann::json& report);

}  // namespace sunshift
