#include "pipeline/refined_proxy.h"

#include <OpenImageIO/hash.h>

#include <chrono>
#include <cmath>
#include <utility>
#include <cstdio>
#include <filesystem>
#include <fstream>

#include "core/error.h"
#include "io/mesh_io.h"

namespace sunshift {

namespace fs = std::filesystem;
using nlohmann::json;

// Fingerprint64 (farmhash, stable across platforms) of the positions and the triangles.
std::string MeshFingerprint(const Mesh& mesh) {
  const uint64_t a = OIIO::farmhash::Fingerprint64(reinterpret_cast<const char*>(mesh.vertices.data()),
                                                    sizeof(float) * static_cast<size_t>(mesh.vertices.size()));
  const uint64_t b = OIIO::farmhash::Fingerprint64(reinterpret_cast<const char*>(mesh.triangles.data()),
                                                    sizeof(int32_t) * static_cast<size_t>(mesh.triangles.size()));
  char hex[40];
  std::snprintf(hex, sizeof hex, "%016llx%016llx", static_cast<unsigned long long>(a),
                static_cast<unsigned long long>(b));
  return hex;
}

namespace {
json Number(double v) { return std::isfinite(v) ? json(v) : json(nullptr); }
}  // namespace

json RefineSceneProxy(Scene* scene, const ProxyRefineOptions& options, const std::string& out_dir) {
  if (!options.enabled) return {{"ran", false}};
  const auto start = std::chrono::steady_clock::now();
  const std::string input_fingerprint = MeshFingerprint(scene->proxy);
  const ProxyRefineResult refined = RefineProxy(scene->proxy, scene->views, options);
  const std::string path = (fs::path(out_dir) / kRefinedProxyFile).string();
  fs::create_directories(out_dir);
  WritePly(path, refined.mesh);
  // Relight and eval read the file back: the record holds the read-back mesh's fingerprint.
  scene->proxy.vertices = ReadMesh(path).vertices;
  json rounds = json::array();
  for (const ProxyRefineRound& r : refined.rounds)
    rounds.push_back({{"searched_vertices", r.searched_vertices}, {"confident_vertices", r.confident_vertices},
                      {"mean_cost_at_zero", r.mean_cost_at_zero}, {"mean_cost_at_best", r.mean_cost_at_best},
                      {"mean_abs_offset_m", r.mean_abs_offset_m}, {"p95_abs_offset_m", r.p95_abs_offset_m},
                      {"max_abs_offset_m", r.max_abs_offset_m}, {"mean_signed_offset_m", r.mean_signed_offset_m},
                      {"cg_iterations", r.cg_iterations}, {"cg_residual", r.cg_residual},
                      {"cg_converged", r.cg_converged}, {"seconds", r.seconds}});
  return {{"ran", true},
          {"file", kRefinedProxyFile},
          {"input_proxy", scene->proxy_path},
          {"input_fingerprint", input_fingerprint},
          {"refined_fingerprint", MeshFingerprint(scene->proxy)},
          {"options", {{"rounds", options.rounds}, {"max_offset_m", options.max_offset_m}, {"step_m", options.step_m},
                       {"min_views", options.min_views}, {"smoothness", options.smoothness},
                       {"screening", options.screening}, {"cg_tolerance", options.cg_tolerance},
                       {"cg_max_iterations", options.cg_max_iterations}}},
          {"moved_vertices", refined.moved_vertices},
          {"vertices", scene->proxy.vertex_count()},
          {"mean_abs_offset_m", refined.mean_abs_offset_m},
          {"rounds", rounds},
          {"seconds", std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count()}};
}

void UseRecordedProxy(Scene* scene, const std::string& out_dir) {
  const std::string lighting = (fs::path(out_dir) / "lighting.json").string();
  std::ifstream file(lighting);
  if (!file) return;  // the caller reports the missing lighting.json
  json doc;
  try {
    doc = json::parse(file);
  } catch (const json::parse_error& e) {
    throw Error(Format(lighting, ": invalid JSON: ", e.what()));
  }
  if (!doc.is_object()) return;
  // The carving runs after the refinement, from its mesh: its record, when it ran, names the final mesh.
  for (const auto& [key, name] : {std::pair<const char*, const char*>{"proxy_carve", kCarvedProxyFile},
                                  std::pair<const char*, const char*>{"proxy_refine", kRefinedProxyFile}}) {
    if (!doc.contains(key)) continue;  // written before the stage existed
    const json& record = doc[key];
    if (!record.is_object() || !record.value("ran", json()).is_boolean())
      throw Error(Format(lighting, ": '", key, "' needs a boolean 'ran'"));
    if (!record["ran"].get<bool>()) continue;
    if (record.value("file", json()) != name || !record.value("input_fingerprint", json()).is_string() ||
        !record.value("refined_fingerprint", json()).is_string())
      throw Error(Format(lighting, ": '", key, "' needs file \"", name,
                         "\" and string input_fingerprint and refined_fingerprint"));
    const std::string expected_input = record["input_fingerprint"].get<std::string>();
    const std::string actual_input = MeshFingerprint(scene->proxy);
    if (expected_input != actual_input)
      throw Error(Format(lighting, ": the proxy was ", key == std::string("proxy_carve") ? "carved" : "refined",
                         " from another mesh than ", scene->proxy_path, " (fingerprint ", expected_input,
                         ", the scene's is ", actual_input, "): rerun decompose"));
    const std::string path = (fs::path(out_dir) / name).string();
    const Mesh recorded = ReadMesh(path);
    if (recorded.triangles.rows() != scene->proxy.triangles.rows() || recorded.triangles != scene->proxy.triangles)
      throw Error(Format(path, ": not the scene proxy's triangles (", recorded.triangle_count(), " triangles, ",
                         scene->proxy.triangle_count(), " expected): rerun decompose"));
    if (MeshFingerprint(recorded) != record["refined_fingerprint"].get<std::string>())
      throw Error(Format(path, ": does not match lighting.json's '", key,
                         "' record (changed after decompose?): rerun decompose"));
    scene->proxy.vertices = recorded.vertices;
    return;
  }
}

json CarveSceneProxy(Scene* scene, const RayTracer& tracer, const std::vector<ViewMaps>& maps,
                     const std::vector<Image>& visibility, const ProxyCarveStageOptions& options,
                     const std::string& input_fingerprint, const std::string& out_dir) {
  if (!options.enabled) return {{"ran", false}};
  const auto start = std::chrono::steady_clock::now();
  if (maps.size() != scene->views.size() || visibility.size() != scene->views.size())
    throw Error(Format("proxy carving: ", maps.size(), " view maps and ", visibility.size(), " visibility images for ",
                       scene->views.size(), " views"));
  const Eigen::AlignedBox3d bounds = CarveBounds(scene->proxy, options.carve);
  FreeSegments free, support;
  json per_view = json::array();
  for (size_t k = 0; k < scene->views.size(); ++k) {
    if (visibility[k].empty()) {
      per_view.push_back({{"name", scene->views[k].name}, {"ran", false}});
      continue;
    }
    SunEvidence e = SunFreeSegments(tracer, scene->views[k].camera, maps[k], visibility[k], scene->views[k].image.valid,
                                    scene->sun_direction, bounds, static_cast<int>(k), options.evidence);
    per_view.push_back({{"name", scene->views[k].name}, {"lit", e.lit_pixels}, {"shadow", e.shadow_pixels},
                        {"support", e.support.size()}, {"grazing", e.grazing_pixels},
                        {"nonfinite", e.nonfinite_pixels}});
    free.insert(free.end(), e.free.begin(), e.free.end());
    support.insert(support.end(), e.support.begin(), e.support.end());
  }
  const double evidence_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  CarveReport r;
  const Mesh carved = CarveProxy(scene->proxy, free, support, options.carve, &r);
  const std::string path = (fs::path(out_dir) / kCarvedProxyFile).string();
  fs::create_directories(out_dir);
  WritePly(path, carved);
  scene->proxy.vertices = ReadMesh(path).vertices;  // relight and eval read the file back
  const SunEvidenceOptions& eo = options.evidence;
  const CarveOptions& co = options.carve;
  return {{"ran", true},
          {"file", kCarvedProxyFile},
          {"input_proxy", scene->proxy_path},
          {"input_fingerprint", input_fingerprint},
          {"refined_fingerprint", MeshFingerprint(scene->proxy)},
          {"evidence_source", options.oracle_v.empty() ? "first pass final v" : "GT visibility (oracle)"},
          {"options", {{"lit_v", eo.lit_v}, {"shadow_v", eo.shadow_v}, {"min_sun_cosine", eo.min_sun_cosine},
                       {"start_offset_m", eo.start_offset_m}, {"support_depth_m", eo.support_depth_m}, {"subpixel", eo.subpixel},
                       {"voxel_m", co.voxel_m}, {"min_free", co.min_free}, {"support_ratio", co.support_ratio},
                       {"max_offset_m", co.max_offset_m}, {"smoothness", co.smoothing.smoothness},
                       {"screening", co.smoothing.screening}, {"cg_tolerance", co.smoothing.cg_tolerance},
                       {"cg_max_iterations", co.smoothing.cg_max_iterations}}},
          {"views", per_view},
          {"free_segments", r.evidence_segments},
          {"support_segments", r.support_segments},
          {"rejected_segments", r.rejected_segments},
          {"grid", {{"voxel_m", r.voxel_m}, {"size", {r.grid.x(), r.grid.y(), r.grid.z()}},
                    {"memory_bytes", r.memory_bytes}, {"evidence_voxels", r.evidence_voxels},
                    {"free_voxels", r.free_voxels}, {"protected_voxels", r.protected_voxels}}},
          {"vertices", scene->proxy.vertex_count()},
          {"tested_vertices", r.tested_vertices},
          {"free_vertices", r.free_vertices},
          {"moved_vertices", r.moved_vertices},
          {"capped_by_thickness", r.capped_by_thickness},
          {"capped_by_max", r.capped_by_max},
          {"median_offset_m", Number(r.median_offset_m)},
          {"p95_offset_m", Number(r.p95_offset_m)},
          {"max_offset_m", Number(r.max_offset_m)},
          {"mean_offset_m", Number(r.mean_offset_m)},
          {"cg_iterations", r.solve.iterations},
          {"cg_residual", Number(r.solve.residual)},
          {"cg_converged", r.solve.converged},
          {"evidence_s", evidence_s},
          {"carve_s", r.seconds},
          {"seconds", std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count()}};
}

}  // namespace sunshift
