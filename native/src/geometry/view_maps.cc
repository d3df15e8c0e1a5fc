#include "geometry/view_maps.h"

namespace sunshift {

ViewMaps RenderViewMaps(const RayTracer& tracer, const Camera& camera, const Progress& progress) {
  const int w = camera.width(), h = camera.height();
  ViewMaps maps;
  maps.depth_m.Resize(w, h, 1);
  maps.normal_world.Resize(w, h, 3);
  maps.triangle_id.Resize(w, h, 1, -1);
  maps.barycentric.Resize(w, h, 3);

  const Eigen::Vector3d center = camera.center_world();
  const Eigen::Matrix3d world_from_camera = camera.camera_from_world_rotation().transpose();
  // Rows in chunks so progress can be reported and cancellation honoured between them.
  const int rows_per_chunk = std::max(1, (1 << 16) / std::max(w, 1));
  for (int y0 = 0; y0 < h; y0 += rows_per_chunk) {
    progress.Report("view maps", static_cast<double>(y0) / h);
    const int y1 = std::min(h, y0 + rows_per_chunk);
    const Eigen::Index n = static_cast<Eigen::Index>(y1 - y0) * w;
    RayBatch rays;
    rays.origins.resize(n, 3);
    rays.directions.resize(n, 3);
    std::vector<float> z_per_unit_t(static_cast<size_t>(n), 0.0f);  // camera z per unit ray length
    for (int y = y0; y < y1; ++y)
      for (int x = 0; x < w; ++x) {
        const Eigen::Index i = static_cast<Eigen::Index>(y - y0) * w + x;
        rays.origins.row(i) = center.cast<float>().transpose();
        const auto ray_camera = camera.CameraRayFromImage({x + 0.5, y + 0.5});
        if (ray_camera) {
          rays.directions.row(i) = (world_from_camera * *ray_camera).cast<float>().transpose();
          z_per_unit_t[static_cast<size_t>(i)] = static_cast<float>(ray_camera->z());
        } else {
          rays.directions.row(i) << 0.0f, 0.0f, 1.0f;  // traced but ignored: z_per_unit_t stays 0
        }
      }
    const HitBatch hits = tracer.Intersect(rays);
    for (int y = y0; y < y1; ++y)
      for (int x = 0; x < w; ++x) {
        const size_t i = static_cast<size_t>(y - y0) * w + x;
        const int32_t tri = hits.triangle[i];
        if (tri < 0 || z_per_unit_t[i] <= 0.0f) continue;
        maps.triangle_id.at(x, y) = tri;
        maps.depth_m.at(x, y) = hits.t[i] * z_per_unit_t[i];
        for (int c = 0; c < 3; ++c) {
          maps.normal_world.at(x, y, c) = tracer.triangle_normals()(tri, c);
          maps.barycentric.at(x, y, c) = hits.barycentric(static_cast<Eigen::Index>(i), c);
        }
      }
  }
  progress.Report("view maps", 1.0);
  return maps;
}

}  // namespace sunshift
