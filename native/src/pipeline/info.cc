#include "pipeline/info.h"

#include <nlohmann/json.hpp>

#include <cmath>
#include <iomanip>
#include <sstream>

#include "geometry/mesh.h"
#include "geometry/raytracer.h"
#include "geometry/view_maps.h"

namespace sunshift {
namespace {

struct ViewSummary {
  std::string name;
  std::string model;
  int width, height;
  double proxy_coverage;  // fraction of pixels whose ray hits the proxy
  double valid_fraction;  // fraction of pixels not clipped / invalid (1 if images not loaded)
  Eigen::Vector3d center;
};

std::vector<ViewSummary> SummariseViews(const Scene& scene, const Progress& progress) {
  const RayTracer tracer(scene.proxy);
  std::vector<ViewSummary> out;
  for (size_t i = 0; i < scene.views.size(); ++i) {
    const View& view = scene.views[i];
    progress.Report("info", static_cast<double>(i) / scene.views.size());
    const ViewMaps maps = RenderViewMaps(tracer, view.camera);
    size_t hits = 0;
    for (int32_t id : maps.triangle_id.values()) hits += id >= 0;
    const double pixels = static_cast<double>(maps.triangle_id.pixel_count());
    double valid = 1.0;
    if (!view.image.valid.empty()) {
      size_t count = 0;
      for (uint8_t v : view.image.valid.values()) count += v;
      valid = count / pixels;
    }
    out.push_back({view.name, CameraModelName(view.camera.model()), view.camera.width(),
                   view.camera.height(), hits / pixels, valid, view.camera.center_world()});
  }
  progress.Report("info", 1.0);
  return out;
}

double ElevationDeg(const Scene& scene) {
  return std::asin(std::clamp(scene.sun_direction.dot(scene.up), -1.0, 1.0)) * 180.0 / M_PI;
}

}  // namespace

std::string DescribeSceneText(const Scene& scene, const Progress& progress) {
  const MeshStats stats = ComputeMeshStats(scene.proxy);
  std::ostringstream out;
  out << std::fixed << std::setprecision(3);
  out << "scene  " << scene.root << "\n";
  out << "proxy  " << scene.proxy_path << ": " << stats.vertices << " vertices, " << stats.triangles
      << " triangles, " << stats.degenerate_triangles << " degenerate, "
      << stats.unreferenced_vertices << " unreferenced vertices, area " << stats.surface_area
      << " m^2\n";
  out << "       bbox [" << stats.bbox_min.transpose() << "] .. [" << stats.bbox_max.transpose() << "]\n";
  out << "sun    direction [" << scene.sun_direction.transpose() << "], elevation "
      << std::setprecision(2) << ElevationDeg(scene) << " deg\n"
      << std::setprecision(3);
  out << "up     [" << scene.up.transpose() << "]\n";
  out << "gt     " << (scene.gt_path ? *scene.gt_path : std::string("none")) << "\n";
  const std::vector<ViewSummary> views = SummariseViews(scene, progress);
  out << "views  " << views.size() << "\n";
  for (const ViewSummary& v : views) {
    out << "  " << std::left << std::setw(16) << v.name << std::right << " " << v.width << "x"
        << v.height << "  " << std::setw(14) << std::left << v.model << std::right
        << " proxy covers " << std::setprecision(1) << std::setw(5) << 100.0 * v.proxy_coverage
        << " %, valid " << std::setw(5) << 100.0 * v.valid_fraction << " %" << std::setprecision(3);
    if (v.proxy_coverage == 0.0) out << "  WARNING: sees none of the proxy";
    out << "\n";
  }
  return out.str();
}

std::string DescribeSceneJson(const Scene& scene, const Progress& progress) {
  const MeshStats stats = ComputeMeshStats(scene.proxy);
  nlohmann::json doc;
  doc["scene"] = scene.root;
  doc["proxy"] = {{"path", scene.proxy_path},
                  {"vertices", stats.vertices},
                  {"triangles", stats.triangles},
                  {"degenerate_triangles", stats.degenerate_triangles},
                  {"unreferenced_vertices", stats.unreferenced_vertices},
                  {"surface_area_m2", stats.surface_area},
                  {"bbox_min", {stats.bbox_min.x(), stats.bbox_min.y(), stats.bbox_min.z()}},
                  {"bbox_max", {stats.bbox_max.x(), stats.bbox_max.y(), stats.bbox_max.z()}}};
  doc["sun"] = {{"direction", {scene.sun_direction.x(), scene.sun_direction.y(), scene.sun_direction.z()}},
                {"elevation_deg", ElevationDeg(scene)}};
  doc["up"] = {scene.up.x(), scene.up.y(), scene.up.z()};
  doc["gt"] = scene.gt_path ? nlohmann::json(*scene.gt_path) : nlohmann::json(nullptr);
  doc["views"] = nlohmann::json::array();
  for (const ViewSummary& v : SummariseViews(scene, progress))
    doc["views"].push_back({{"name", v.name},
                            {"width", v.width},
                            {"height", v.height},
                            {"model", v.model},
                            {"proxy_coverage", v.proxy_coverage},
                            {"valid_fraction", v.valid_fraction},
                            {"center", {v.center.x(), v.center.y(), v.center.z()}}});
  return doc.dump(2);
}

}  // namespace sunshift
