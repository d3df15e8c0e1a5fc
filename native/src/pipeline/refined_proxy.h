// The refined proxy of one decompose run (geometry/proxy_refine.h, `decompose --refine-proxy`):
// decompose writes it to out/proxy_refined.ply and records it in lighting.json's "proxy_refine";
// relight and eval swap it in for the scene's proxy, so every stage and every later step sees the
// same mesh. The scene's own proxy file is never modified.
#pragma once

#include <nlohmann/json.hpp>
#include <string>

#include "geometry/proxy_refine.h"
#include "io/scene.h"

namespace sunshift {

inline constexpr const char* kRefinedProxyFile = "proxy_refined.ply";

// Refines scene->proxy from scene->views (images loaded), writes out_dir/proxy_refined.ply
// atomically, replaces scene->proxy by the refined mesh and returns the lighting.json record
// ({"ran": false} when options.enabled is false; the scene is then untouched).
nlohmann::json RefineSceneProxy(Scene* scene, const ProxyRefineOptions& options, const std::string& out_dir);

// Reads out_dir/lighting.json's "proxy_refine" record; where it says the proxy was refined, checks it
// against scene->proxy (same triangles, the recorded fingerprint of the input proxy) and replaces
// scene->proxy's vertices by out_dir/proxy_refined.ply's. No record (older outputs, the flag off):
// the scene is untouched. Throws Error naming the file for a bad record or a mismatching mesh.
void UseRecordedProxy(Scene* scene, const std::string& out_dir);

}  // namespace sunshift
