#include "pipeline/casters.h"

#include <OpenImageIO/hash.h>
#include <sys/stat.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <sstream>

#include "core/error.h"
#include "io/atomic_file.h"
#include "io/mesh_io.h"
#include "pipeline/relight.h"

namespace sunshift {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {
constexpr double kMinClusterFraction = 1e-3;  // of the image's pixels: the cap on min_cluster_pixels
constexpr const char* kFusedFormat = "sunshift-fused-caster/1";

std::string HexOf(uint64_t x) {
  std::ostringstream out;
  out << std::hex << std::setw(16) << std::setfill('0') << x;
  return out.str();
}

// 64-bit fingerprints of byte ranges (farmhash's Fingerprint64: stable across platforms and
// releases, unlike std::hash), chained: each piece's fingerprint is appended to a key that is
// fingerprinted at the end.
class Fingerprinter {
 public:
  void Bytes(const void* data, size_t size) { Piece(OIIO::farmhash::Fingerprint64(static_cast<const char*>(data), size)); }
  void Piece(uint64_t fingerprint) { key_.append(reinterpret_cast<const char*>(&fingerprint), sizeof fingerprint); }
  void Text(const std::string& text) { Bytes(text.data(), text.size()); }
  void Number(double x) { Bytes(&x, sizeof x); }
  void Vector(const Eigen::Vector3d& v) {
    for (int k = 0; k < 3; ++k) Number(v[k]);
  }
  std::string Hex() const { return HexOf(OIIO::farmhash::Fingerprint64(key_.data(), key_.size())); }

 private:
  std::string key_;
};

std::string MeshFingerprint(const Mesh& mesh) {
  Fingerprinter f;
  f.Bytes(mesh.vertices.data(), sizeof(float) * static_cast<size_t>(mesh.vertices.size()));
  f.Bytes(mesh.triangles.data(), sizeof(int32_t) * static_cast<size_t>(mesh.triangles.size()));
  return f.Hex();
}

json FusionCountsJson(const FusionCounts& c) {
  return {{"triangles_in", c.triangles_in}, {"triangles_removed", c.triangles_removed}, {"lit_rays", c.lit_rays}};
}
}  // namespace

FusionView FusionViewOf(const PixelLighting& geometry, const ViewCaster& sheet, const Image& visibility,
                        const Camera& camera) {
  return {geometry, sheet.shadow_mask, &visibility, &sheet.moved_to_light, MinClusterPixels(camera)};
}

int MinClusterPixels(const Camera& camera, const CasterOptions& options) {
  // The thesis' 100-px minimum cluster is for its photos (megapixels); on a small image it would
  // remove every shadow. Cap it at 0.1 % of the image (77 px at 320×240), never below 4 px.
  const double area = static_cast<double>(camera.width()) * camera.height();
  return std::min(options.min_cluster_pixels, std::max(4, static_cast<int>(std::lround(kMinClusterFraction * area))));
}

ViewCaster BuildCasterFromLayers(const View& view, const PixelLighting& geometry, const IntrinsicLayers& layers,
                                 const RayTracer& proxy, const Eigen::Vector3d& sun_direction, const Eigen::Vector3d& up,
                                 const CasterOptions& options) {
  const CasterInput input{view.camera, geometry, layers.visibility, layers.shadow_label, proxy, sun_direction, up};
  CasterOptions scaled = options;
  scaled.min_cluster_pixels = MinClusterPixels(view.camera, options);
  return BuildViewCaster(input, scaled);
}

json CasterCountsJson(const CasterCounts& c) {
  return {{"covered_pixels", c.covered_pixels},
          {"attached_pixels", c.attached_pixels},
          {"shadow_pixels", c.shadow_pixels},
          {"proxy_hits", c.proxy_hits},
          {"filled_nearest", c.filled_nearest},
          {"filled_standing", c.filled_standing},
          {"clusters", c.clusters},
          {"clusters_removed_small", c.clusters_removed_small},
          {"clusters_removed_unsupported", c.clusters_removed_unsupported},
          {"clusters_standing", c.clusters_standing},
          {"pixels_moved_to_light", c.pixels_moved_to_light},
          {"lit_rays", c.lit_rays},
          {"blocks_split_caster_jump", c.blocks_split_caster_jump},
          {"triangles_built", c.triangles_built},
          {"triangles_removed_lit", c.triangles_removed_lit}};
}

ViewCaster RelightSheet(const ViewCaster& caster, const PixelLighting& geometry, const RayTracer& proxy,
                        const Eigen::Vector3d& sun_direction) {
  const NewSunOptions defaults;
  return CasterWhereProxyDisagrees(
      caster, ProxyLitCrossings(geometry, caster.shadow_mask, proxy, sun_direction, defaults.ray_offset),
      defaults.max_lit_hits);
}

json BuildAndWriteCasters(const Scene& scene, const RayTracer& proxy, const std::vector<PixelLighting>& pixels,
                          const Eigen::Vector3d& sun_direction, const Eigen::Vector3d& up, const std::string& out_dir,
                          const CasterOptions& options, const Progress& progress, const FusionOptions& fusion) {
  if (pixels.size() != scene.views.size()) throw InternalError("BuildAndWriteCasters: one PixelLighting per view");
  json report = json::array();
  const fs::path out(out_dir);
  std::vector<ViewCaster> sheets;  // per view, the relight sheet (RelightSheet) for the fusion
  std::vector<Image> visibility;   // per view, the layers' v_sun for the fusion's lit vote
  sheets.reserve(scene.views.size());
  visibility.reserve(scene.views.size());
  for (size_t k = 0; k < scene.views.size(); ++k) {
    progress.Report("casters", static_cast<double>(k) / scene.views.size());
    const View& view = scene.views[k];
    const std::string layers_path = (out / "layers" / (view.name + ".exr")).string();
    const std::optional<IntrinsicLayers> layers =
        ReadLayersFile(layers_path, view.camera.width(), view.camera.height());
    if (!layers) throw InternalError("stage 8 runs after the layers are written: " + layers_path);
    const ViewCaster caster = BuildCasterFromLayers(view, pixels[k], *layers, proxy, sun_direction, up, options);
    sheets.push_back(RelightSheet(caster, pixels[k], proxy, sun_direction));
    visibility.push_back(layers->visibility);
    const fs::path path = out / "casters" / (view.name + ".ply");
    json entry = CasterCountsJson(caster.counts);
    entry["name"] = view.name;
    if (caster.mesh.triangle_count() > 0) {
      WritePly(path.string(), caster.mesh);
      entry["file"] = fs::relative(path, out).generic_string();
    } else {
      // A view without cast shadows has no caster: no file (a PLY cannot be empty), and no stale one.
      std::error_code ec;
      fs::remove(path, ec);
      entry["file"] = nullptr;
      entry["why"] = "no cast-shadow pixels left after cluster removal: nothing to cast";
    }
    entry["vertices"] = caster.mesh.vertex_count();
    entry["triangles"] = static_cast<size_t>(caster.mesh.triangles.rows());
    report.push_back(entry);
  }
  // One caster for all views, as RelightSession would fuse it (BuildFusedCaster).
  std::vector<const ViewCaster*> pointers;
  std::vector<FusionView> views;
  for (size_t k = 0; k < sheets.size(); ++k) {
    pointers.push_back(&sheets[k]);
    views.push_back(FusionViewOf(pixels[k], sheets[k], visibility[k], scene.views[k].camera));
  }
  FusionCounts counts;
  const Mesh fused = FuseCasters(pointers, views, proxy, sun_direction, up, fusion, &counts);
  const LayersFingerprints layers = FingerprintLayersFiles(scene, (out / "layers").string());
  WriteFusedCaster(out_dir, fused, counts, FusedCasterFingerprint(scene, sun_direction, up, layers, fusion), layers);
  json fused_report = FusionCountsJson(counts);
  fused_report["file"] = fused.triangle_count() > 0 ? json("casters/fused.ply") : json(nullptr);
  fused_report["stamp"] = "casters/fused.json";
  fused_report["vertices"] = fused.vertex_count();
  fused_report["triangles"] = fused.triangle_count();
  fused_report["lit_vote"] = fusion.lit_vote == LitVote::kContinuous ? "continuous"
                             : fusion.lit_vote == LitVote::kNarrow   ? "narrow"
                                                                     : "threshold";
  if (fusion.lit_vote == LitVote::kNarrow)
    fused_report["narrow_vote"] = {{"v_ramp", fusion.narrow_v_ramp},
                                   {"cluster_ramp", fusion.narrow_cluster_ramp},
                                   {"max_lit", fusion.narrow_max_lit}};
  progress.Report("casters", 1.0);
  return {{"views", report}, {"fused", fused_report}};
}

LayersFingerprints FingerprintLayersFiles(const Scene& scene, const std::string& layers_dir) {
  LayersFingerprints fingerprints;
  for (const View& view : scene.views) {
    // A missing file fingerprints as empty: the fusion then fails anyway.
    std::ifstream file(fs::path(layers_dir) / (view.name + ".exr"), std::ios::binary);
    const std::string bytes((std::istreambuf_iterator<char>(file)), std::istreambuf_iterator<char>());
    fingerprints[view.name] = OIIO::farmhash::Fingerprint64(bytes.data(), bytes.size());
  }
  return fingerprints;
}

namespace {
// a < b for two file times.
bool Before(const timespec& a, const timespec& b) {
  return a.tv_sec < b.tv_sec || (a.tv_sec == b.tv_sec && a.tv_nsec < b.tv_nsec);
}
}  // namespace

LayersFingerprints StampedLayersFingerprints(const Scene& scene, const std::string& out_dir) {
  const fs::path stamp_path = fs::path(out_dir) / "casters" / "fused.json";
  struct stat stamp_stat;
  if (::stat(stamp_path.c_str(), &stamp_stat) != 0) return {};
  for (const View& view : scene.views) {
    const fs::path path = fs::path(out_dir) / "layers" / (view.name + ".exr");
    struct stat file;
    if (::stat(path.c_str(), &file) != 0 || !S_ISREG(file.st_mode) || file.st_dev != stamp_stat.st_dev ||
        !Before(file.st_ctim, stamp_stat.st_ctim))
      return {};
  }
  std::ifstream in(stamp_path);
  const json stamp = json::parse(in, nullptr, /*allow_exceptions=*/false);
  if (!stamp.is_object() || !stamp.contains("layers") || !stamp["layers"].is_object()) return {};
  LayersFingerprints stored;
  for (const View& view : scene.views) {
    const json& hex = stamp["layers"].value(view.name, json());
    if (!hex.is_string() || hex.get<std::string>().size() != 16) return {};
    const std::string text = hex.get<std::string>();
    if (text.find_first_not_of("0123456789abcdef") != std::string::npos) return {};
    stored[view.name] = std::stoull(text, nullptr, 16);
  }
  return stored;
}

LayersFingerprints CurrentLayersFingerprints(const Scene& scene, const std::string& out_dir) {
  LayersFingerprints stored = StampedLayersFingerprints(scene, out_dir);
  return stored.empty() ? FingerprintLayersFiles(scene, (fs::path(out_dir) / "layers").string()) : stored;
}

std::string FusedCasterFingerprint(const Scene& scene, const Eigen::Vector3d& sun_direction, const Eigen::Vector3d& up,
                                   const LayersFingerprints& layers, const FusionOptions& fusion) {
  Fingerprinter f;
  f.Text(kFusedFormat);
  f.Vector(sun_direction);
  f.Vector(up);
  // The options the relight caster and the fusion are built with (their defaults, as relight uses).
  const CasterOptions c;
  for (const double x : {c.shadow_visibility, double(c.max_lit_hits), double(c.min_cluster_pixels),
                         c.min_cluster_proxy_hits, c.standing_run_percentile, double(int(c.unsupported_clusters)),
                         c.max_depth_jump, c.max_caster_distance_jump, c.caster_distance_jump_floor_px, c.ray_offset})
    f.Number(x);
  const FusionOptions& u = fusion;
  for (const double x : {double(u.window_radius), double(u.max_lit_hits), u.ray_offset}) f.Number(x);
  if (fusion.lit_vote != LitVote::kThreshold) {
    f.Text("lit_vote");
    f.Number(double(int(fusion.lit_vote)));
    f.Number(fusion.shadow_visibility);
    if (fusion.lit_vote == LitVote::kNarrow)
      for (const double x : {fusion.narrow_v_ramp, fusion.narrow_cluster_ramp, fusion.narrow_max_lit}) f.Number(x);
  }
  const NewSunOptions n;
  for (const double x : {double(n.max_lit_hits), n.ray_offset}) f.Number(x);
  f.Bytes(scene.proxy.vertices.data(), sizeof(float) * static_cast<size_t>(scene.proxy.vertices.size()));
  f.Bytes(scene.proxy.triangles.data(), sizeof(int32_t) * static_cast<size_t>(scene.proxy.triangles.size()));
  for (const View& view : scene.views) {
    const Camera& camera = view.camera;
    f.Text(view.name);
    f.Number(static_cast<double>(camera.model()));
    f.Number(camera.width());
    f.Number(camera.height());
    for (const double p : camera.params()) f.Number(p);
    const Eigen::Matrix3d r = camera.camera_from_world_rotation();
    f.Bytes(r.data(), sizeof(double) * 9);
    f.Vector(camera.camera_from_world_translation());
    const auto layers_fingerprint = layers.find(view.name);
    if (layers_fingerprint == layers.end()) throw InternalError("FusedCasterFingerprint: no layers fingerprint of " + view.name);
    f.Piece(layers_fingerprint->second);
  }
  return f.Hex();
}

void WriteFusedCaster(const std::string& out_dir, const Mesh& fused, const FusionCounts& counts,
                      const std::string& fingerprint, const LayersFingerprints& layers) {
  const fs::path dir = fs::path(out_dir) / "casters";
  fs::create_directories(dir);
  json layers_json = json::object();
  for (const auto& [name, fingerprint_of_file] : layers) layers_json[name] = HexOf(fingerprint_of_file);
  // The stamp goes first: a run killed between the two files leaves a stamp whose mesh
  // fingerprint the old PLY does not match, so it is never loaded.
  json stamp = {{"format", kFusedFormat},
                {"what", "one shadow caster fused from every view's (relight loads it instead of fusing again "
                         "when 'inputs' matches the fingerprint of the layers, cameras, proxy, sun and options; "
                         "'layers' holds each layers file's, used while no layers file changed since this stamp)"},
                {"inputs", fingerprint},
                {"layers", layers_json},
                {"mesh", fused.triangle_count() > 0 ? json(MeshFingerprint(fused)) : json(nullptr)},
                {"vertices", fused.vertex_count()},
                {"triangles", fused.triangle_count()},
                {"fusion", FusionCountsJson(counts)}};
  WriteTextAtomically((dir / "fused.json").string(), stamp.dump(2) + "\n");
  const fs::path ply = dir / "fused.ply";
  if (fused.triangle_count() > 0) {
    WritePly(ply.string(), fused);
  } else {
    std::error_code ec;
    fs::remove(ply, ec);
  }
}

std::shared_ptr<const Mesh> ReadFusedCaster(const std::string& out_dir, const std::string& fingerprint,
                                            FusionCounts* counts, std::string* why_not) {
  const fs::path dir = fs::path(out_dir) / "casters";
  const std::string stamp_path = (dir / "fused.json").string(), ply = (dir / "fused.ply").string();
  auto no = [&](const std::string& why) {
    if (why_not) *why_not = why;
    return std::shared_ptr<const Mesh>();
  };
  std::ifstream file(stamp_path);
  if (!file) return no(stamp_path + " not found");
  json stamp;
  try {
    stamp = json::parse(file);
  } catch (const json::parse_error&) {
    return no(stamp_path + " is not valid JSON");
  }
  const auto text = [&](const char* key) {
    return stamp.is_object() && stamp.contains(key) && stamp[key].is_string() ? stamp[key].get<std::string>() : "";
  };
  if (text("format") != kFusedFormat) return no(stamp_path + " has another format");
  if (text("inputs") != fingerprint)
    return no(stamp_path + " is stale (the layers, cameras, proxy, sun or options changed since it was written)");
  FusionCounts c;
  try {
    const json& fusion = stamp.at("fusion");
    c.triangles_in = fusion.at("triangles_in").get<size_t>();
    c.triangles_removed = fusion.at("triangles_removed").get<size_t>();
    c.lit_rays = fusion.at("lit_rays").get<size_t>();
  } catch (const json::exception&) {
    return no(stamp_path + " lacks the fusion counts");
  }
  auto mesh = std::make_shared<Mesh>();
  if (!(stamp.contains("triangles") && stamp["triangles"] == json(0))) {
    try {
      *mesh = ReadMesh(ply);
    } catch (const Error& e) {
      return no(e.what());
    }
    if (text("mesh") != MeshFingerprint(*mesh))
      return no(ply + " does not match its stamp " + stamp_path);
  }
  if (counts) *counts = c;
  return mesh;
}

}  // namespace sunshift
