#include "lighting/gather.h"

#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>

#include "core/error.h"

namespace sunshift {

namespace {

// Bilinear sample of a 3-channel image at continuous pixel coordinates (COLMAP convention:
// pixel centres at +0.5). Returns false if any of the four taps is invalid.
bool SampleBilinear(const Image& image, const Mask& valid, double px, double py, Eigen::Vector3f* out) {
  const double x = px - 0.5, y = py - 0.5;
  const int x0 = static_cast<int>(std::floor(x)), y0 = static_cast<int>(std::floor(y));
  if (x0 < 0 || y0 < 0 || x0 + 1 >= image.width() || y0 + 1 >= image.height()) return false;
  const float fx = static_cast<float>(x - x0), fy = static_cast<float>(y - y0);
  Eigen::Vector3f value = Eigen::Vector3f::Zero();
  for (int dy = 0; dy < 2; ++dy)
    for (int dx = 0; dx < 2; ++dx) {
      if (!valid.empty() && !valid.at(x0 + dx, y0 + dy)) return false;
      const float w = (dx ? fx : 1 - fx) * (dy ? fy : 1 - fy);
      value += w * Eigen::Map<const Eigen::Vector3f>(image.pixel(x0 + dx, y0 + dy));
    }
  *out = value;
  return true;
}

// Depth at the pixel containing (px, py) if its 3x3 neighbourhood is all proxy and smooth.
bool SmoothDepth(const ViewMaps& maps, double px, double py, double ratio, float* depth) {
  const int x = static_cast<int>(px), y = static_cast<int>(py);
  if (x < 1 || y < 1 || x + 1 >= maps.depth_m.width() || y + 1 >= maps.depth_m.height()) return false;
  float lo = std::numeric_limits<float>::infinity(), hi = 0.0f;
  for (int dy = -1; dy <= 1; ++dy)
    for (int dx = -1; dx <= 1; ++dx) {
      if (maps.triangle_id.at(x + dx, y + dy) < 0) return false;
      const float d = maps.depth_m.at(x + dx, y + dy);
      lo = std::min(lo, d);
      hi = std::max(hi, d);
    }
  if (!(lo > 0.0f) || hi > lo * (1.0 + ratio)) return false;
  *depth = maps.depth_m.at(x, y);
  return true;
}

}  // namespace

VertexRadiance GatherVertexRadiance(const Mesh& mesh, const std::vector<View>& views,
                                    const std::vector<ViewMaps>& maps, const GatherOptions& options,
                                    const Progress& progress) {
  if (views.size() != maps.size()) throw InternalError("one ViewMaps per view expected");
  const Eigen::Index n = mesh.vertices.rows();
  VertexRadiance out;
  out.normals = VertexNormals(mesh, options.normal_filter, &out.normal_filter);
  out.median_radiance = Points3f::Zero(n, 3);
  out.view_count.assign(static_cast<size_t>(n), 0);

  // Samples per vertex, view-major so each view's image is read once: samples[v] gets one RGB per
  // view that sees v. Stored flat per view to keep the parallel loop simple.
  std::vector<std::vector<Eigen::Vector3f>> samples(static_cast<size_t>(n));
  for (size_t k = 0; k < views.size(); ++k) {
    progress.Report("gather", static_cast<double>(k) / views.size());
    const View& view = views[k];
    const Camera& camera = view.camera;
    const Eigen::Vector3d center = camera.center_world();
    std::vector<Eigen::Vector3f> view_sample(static_cast<size_t>(n));
    std::vector<Eigen::Vector2f> view_pixel(static_cast<size_t>(n));
    std::vector<uint8_t> seen(static_cast<size_t>(n), 0);
    tbb::parallel_for(Eigen::Index(0), n, [&](Eigen::Index v) {
      const Eigen::Vector3d p = mesh.vertices.row(v).cast<double>().transpose();
      const Eigen::Vector3d normal = out.normals.row(v).cast<double>().transpose();
      const Eigen::Vector3d to_camera = center - p;
      const double distance = to_camera.norm();
      if (!(distance > 0.0) || normal.dot(to_camera) < options.min_view_cosine * distance) return;
      const Eigen::Vector3d p_camera = camera.camera_from_world_rotation() * p + camera.camera_from_world_translation();
      const auto pixel = camera.ImageFromCamera(p_camera);
      if (!pixel) return;
      float depth = 0.0f;
      if (!SmoothDepth(maps[k], pixel->x(), pixel->y(), options.discontinuity_ratio, &depth)) return;
      if (std::abs(p_camera.z() - depth) > options.depth_tolerance * depth) return;  // occluded
      Eigen::Vector3f radiance;
      if (!SampleBilinear(view.image.rgb, view.image.valid, pixel->x(), pixel->y(), &radiance)) return;
      view_sample[static_cast<size_t>(v)] = radiance;
      view_pixel[static_cast<size_t>(v)] = pixel->cast<float>();
      seen[static_cast<size_t>(v)] = 1;
    });
    out.view_samples.emplace_back();
    for (Eigen::Index v = 0; v < n; ++v)
      if (seen[static_cast<size_t>(v)]) {
        samples[static_cast<size_t>(v)].push_back(view_sample[static_cast<size_t>(v)]);
        out.view_samples.back().push_back({static_cast<int>(v), view_pixel[static_cast<size_t>(v)]});
      }
  }
  // Per-channel median: robust to the views where an inaccurate proxy picks the wrong surface.
  tbb::parallel_for(Eigen::Index(0), n, [&](Eigen::Index v) {
    std::vector<Eigen::Vector3f>& s = samples[static_cast<size_t>(v)];
    out.view_count[static_cast<size_t>(v)] = static_cast<int>(s.size());
    if (s.empty()) return;
    std::vector<float> channel(s.size());
    for (int c = 0; c < 3; ++c) {
      for (size_t i = 0; i < s.size(); ++i) channel[i] = s[i][c];
      const size_t mid = channel.size() / 2;
      std::nth_element(channel.begin(), channel.begin() + mid, channel.end());
      float median = channel[mid];
      if (channel.size() % 2 == 0) {
        median = 0.5f * (median + *std::max_element(channel.begin(), channel.begin() + mid));
      }
      out.median_radiance(v, c) = median;
    }
  });
  for (int count : out.view_count) out.seen_vertices += count > 0;
  progress.Report("gather", 1.0);
  return out;
}

}  // namespace sunshift
