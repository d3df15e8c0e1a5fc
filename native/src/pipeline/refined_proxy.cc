#include "pipeline/refined_proxy.h"

#include <OpenImageIO/hash.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>

#include "core/error.h"
#include "io/mesh_io.h"

namespace sunshift {
namespace {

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
  if (!doc.is_object() || !doc.contains("proxy_refine")) return;  // written before the refinement existed
  const json& record = doc["proxy_refine"];
  if (!record.is_object() || !record.value("ran", json()).is_boolean())
    throw Error(Format(lighting, ": 'proxy_refine' needs a boolean 'ran'"));
  if (!record["ran"].get<bool>()) return;
  if (record.value("file", json()) != kRefinedProxyFile || !record.value("input_fingerprint", json()).is_string() ||
      !record.value("refined_fingerprint", json()).is_string())
    throw Error(Format(lighting, ": 'proxy_refine' needs file \"", kRefinedProxyFile,
                       "\" and string input_fingerprint and refined_fingerprint"));
  const std::string expected_input = record["input_fingerprint"].get<std::string>();
  const std::string actual_input = MeshFingerprint(scene->proxy);
  if (expected_input != actual_input)
    throw Error(Format(lighting, ": the proxy was refined from another mesh than ", scene->proxy_path,
                       " (fingerprint ", expected_input, ", the scene's is ", actual_input, "): rerun decompose"));
  const std::string path = (fs::path(out_dir) / kRefinedProxyFile).string();
  const Mesh refined = ReadMesh(path);
  if (refined.triangles.rows() != scene->proxy.triangles.rows() || refined.triangles != scene->proxy.triangles)
    throw Error(Format(path, ": not the scene proxy's triangles (", refined.triangle_count(), " triangles, ",
                       scene->proxy.triangle_count(), " expected): rerun decompose"));
  if (MeshFingerprint(refined) != record["refined_fingerprint"].get<std::string>())
    throw Error(Format(path, ": does not match lighting.json's 'proxy_refine' record (changed after decompose?): "
                             "rerun decompose"));
  scene->proxy.vertices = refined.vertices;
}

}  // namespace sunshift
