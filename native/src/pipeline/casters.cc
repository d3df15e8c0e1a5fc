#include "pipeline/casters.h"

#include <algorithm>
#include <cmath>
#include <filesystem>

#include "core/error.h"
#include "io/mesh_io.h"
#include "pipeline/relight.h"

namespace sunshift {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {
constexpr double kMinClusterFraction = 1e-3;  // of the image's pixels: the cap on min_cluster_pixels
}  // namespace

ViewCaster BuildCasterFromLayers(const View& view, const PixelLighting& geometry, const IntrinsicLayers& layers,
                                 const RayTracer& proxy, const Eigen::Vector3d& sun_direction, const Eigen::Vector3d& up,
                                 const CasterOptions& options) {
  const CasterInput input{view.camera, geometry, layers.visibility, layers.shadow_label, proxy, sun_direction, up};
  // The thesis' 100-px minimum cluster is for its photos (megapixels); on a small image it would
  // remove every shadow. Cap it at 0.1 % of the image (77 px at 320×240), never below 4 px.
  CasterOptions scaled = options;
  const double area = static_cast<double>(view.camera.width()) * view.camera.height();
  scaled.min_cluster_pixels =
      std::min(options.min_cluster_pixels, std::max(4, static_cast<int>(std::lround(kMinClusterFraction * area))));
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

json BuildAndWriteCasters(const Scene& scene, const RayTracer& proxy, const std::vector<PixelLighting>& pixels,
                          const Eigen::Vector3d& up, const std::string& out_dir, const CasterOptions& options,
                          const Progress& progress) {
  if (pixels.size() != scene.views.size()) throw InternalError("BuildAndWriteCasters: one PixelLighting per view");
  json report = json::array();
  const fs::path out(out_dir);
  for (size_t k = 0; k < scene.views.size(); ++k) {
    progress.Report("casters", static_cast<double>(k) / scene.views.size());
    const View& view = scene.views[k];
    const std::string layers_path = (out / "layers" / (view.name + ".exr")).string();
    const std::optional<IntrinsicLayers> layers =
        ReadLayersFile(layers_path, view.camera.width(), view.camera.height());
    if (!layers) throw InternalError("stage 8 runs after the layers are written: " + layers_path);
    const ViewCaster caster = BuildCasterFromLayers(view, pixels[k], *layers, proxy, scene.sun_direction, up, options);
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
  progress.Report("casters", 1.0);
  return report;
}

}  // namespace sunshift
