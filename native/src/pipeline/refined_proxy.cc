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

// Spreads each camera-ray segment (from the camera centre to where the pixel's ray stops being free)
// over subpixel² rays from the same centre across the pixel's footprint at the segment's end (the
// footprint is |to - from| / focal wide), each with the segment's weight × weight: one ray per
// pixel would leave most of a few-cm grid's voxels between the pixels' rays untouched.
void AppendCameraRaySubrays(const FreeSegments& rays, const std::vector<View>& views, int subpixel, double weight,
                            FreeSegments* out) {
  for (const FreeSegment& s : rays) {
    if (s.view < 0 || s.view >= static_cast<int>(views.size()) || !(s.weight > 0.0f)) continue;
    const Camera& camera = views[static_cast<size_t>(s.view)].camera;
    const Eigen::Vector3d d = s.to - s.from;
    const double length = d.norm();
    const double focal = std::max(camera.focal_x(), camera.focal_y());
    if (!(length > 0.0) || !std::isfinite(length) || !(focal > 0.0)) continue;
    const Eigen::Vector3d axis = d / length;
    const Eigen::Vector3d u = axis.unitOrthogonal(), v = axis.cross(u);
    const double pixel = length / focal;  // the footprint's width at the segment's end
    for (int i = 0; i < subpixel; ++i)
      for (int j = 0; j < subpixel; ++j) {
        const double a = ((i + 0.5) / subpixel - 0.5) * pixel, b = ((j + 0.5) / subpixel - 0.5) * pixel;
        FreeSegment sub = s;
        sub.to = s.to + a * u + b * v;
        sub.weight = static_cast<float>(s.weight * weight);
        out->push_back(sub);
      }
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
  if (!options.sun_rays && !options.camera_rays)
    throw Error("proxy carving: neither sun rays nor camera rays selected as evidence");
  if (options.camera_subpixel < 1 || !(options.camera_weight > 0.0) || !std::isfinite(options.camera_weight))
    throw Error(Format("proxy carving: camera_subpixel ", options.camera_subpixel, " and camera_weight ",
                       options.camera_weight, " must be >= 1 and > 0"));
  FreeSegments free, support;
  json per_view = json::array();
  for (size_t k = 0; k < scene->views.size() && options.sun_rays; ++k) {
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
  const size_t sun_segments = free.size();
  json camera = {{"ran", false}};
  if (options.camera_rays) {
    SilhouetteReport sr;
    const FreeSegments rays = SilhouetteFreeSegments(scene->views, tracer, options.silhouette, &sr);
    const size_t before = free.size();
    AppendCameraRaySubrays(rays, scene->views, options.camera_subpixel, options.camera_weight, &free);
    camera = {{"ran", true}, {"segments", rays.size()}, {"subrays", free.size() - before},
              {"subpixel", options.camera_subpixel}, {"weight", options.camera_weight},
              {"pixels", sr.pixels}, {"misses", sr.misses}};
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
          {"evidence_source", !options.sun_rays ? "camera rays only"
                              : options.oracle_v.empty() ? "first pass final v" : "GT visibility (oracle)"},
          {"options", {{"lit_v", eo.lit_v}, {"shadow_v", eo.shadow_v}, {"min_sun_cosine", eo.min_sun_cosine},
                       {"start_offset_m", eo.start_offset_m}, {"support_depth_m", eo.support_depth_m}, {"subpixel", eo.subpixel},
                       {"voxel_m", co.voxel_m}, {"min_free", co.min_free}, {"support_ratio", co.support_ratio},
                       {"max_offset_m", co.max_offset_m}, {"smoothness", co.smoothing.smoothness},
                       {"screening", co.smoothing.screening}, {"cg_tolerance", co.smoothing.cg_tolerance},
                       {"cg_max_iterations", co.smoothing.cg_max_iterations}}},
          {"views", per_view},
          {"sun_rays", options.sun_rays},
          {"sun_segments", sun_segments},
          {"camera_rays", camera},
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
