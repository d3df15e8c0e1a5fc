#include "intrinsic/band_env.h"

#include <algorithm>
#include <cmath>
#include <deque>

#include "core/error.h"
#include "intrinsic/pixel_layers.h"

namespace sunshift {

BandEnvResult GatherBandEnvShading(const RayTracer& tracer, const Image& radiance, const PixelLighting& lighting,
                                   const Points3f& vertex_radiance, const std::vector<int>& view_count,
                                   const EnvironmentMap& env, const IrradianceOptions& irradiance, size_t view_index,
                                   const BandEnvOptions& options, IntrinsicLayers* layers) {
  if (options.band_px < 0 || options.feather_px < 0)
    throw Error(Format("band S_env: band_px and feather_px must be >= 0, got ", options.band_px, " and ",
                       options.feather_px));
  BandEnvResult out;
  IntrinsicLayers& l = *layers;
  const int w = lighting.covered.width(), h = lighting.covered.height();
  if (!l.visibility.SameSize(lighting.covered) || !radiance.SameSize(lighting.covered))
    throw InternalError("band S_env: layers, photo and pixel lighting differ in size");

  // Steps from the nearest boundary pixel (either side of a v < 0.5 edge between sun-facing pixels),
  // by a multi-source BFS over the covered pixels, up to band_px.
  Mask sunward(w, h, 1, 0);
  for (size_t p = 0; p < sunward.pixel_count(); ++p)
    sunward.values()[p] = lighting.covered.values()[p] && lighting.sun_cosine.values()[p] > 0.0f;
  const Mask edge = BoundaryBand(l.visibility, sunward, 0);
  std::vector<int> steps(static_cast<size_t>(w) * h, -1);
  std::deque<int> queue;
  for (int i = 0; i < w * h; ++i)
    if (edge.values()[static_cast<size_t>(i)]) {
      steps[static_cast<size_t>(i)] = 0;
      queue.push_back(i);
    }
  std::vector<int> band;
  while (!queue.empty()) {
    const int i = queue.front();
    queue.pop_front();
    band.push_back(i);
    const int x = i % w, y = i / w, next = steps[static_cast<size_t>(i)] + 1;
    if (next > options.band_px) continue;
    for (auto [dx, dy] : {std::pair{1, 0}, {-1, 0}, {0, 1}, {0, -1}}) {
      const int qx = x + dx, qy = y + dy;
      if (qx < 0 || qy < 0 || qx >= w || qy >= h) continue;
      const size_t q = static_cast<size_t>(qy) * w + qx;
      if (steps[q] >= 0 || !lighting.covered.values()[q]) continue;
      steps[q] = next;
      queue.push_back(static_cast<int>(q));
    }
  }
  if (band.empty()) {
    out.message = "no shadow boundary: S_env splatted from the vertices";
    return out;
  }
  std::sort(band.begin(), band.end());  // raster order: the batch (hence nothing) depends on BFS order

  // Stage 3's estimator at the band pixels' points.
  const float offset = RayOffset(tracer.mesh(), irradiance.ray_offset);
  const Eigen::Index n = static_cast<Eigen::Index>(band.size());
  Points3f origins(n, 3), normals(n, 3);
  std::vector<uint64_t> streams(band.size());
  for (Eigen::Index k = 0; k < n; ++k) {
    const int i = band[static_cast<size_t>(k)];
    const int x = i % w, y = i / w;
    const Eigen::RowVector3f normal = Eigen::Map<const Eigen::RowVector3f>(lighting.normal_world.pixel(x, y));
    normals.row(k) = normal;
    origins.row(k) = Eigen::Map<const Eigen::RowVector3f>(lighting.position_world.pixel(x, y)) + offset * normal;
    streams[static_cast<size_t>(k)] = (static_cast<uint64_t>(view_index) + 1) << 32 | static_cast<uint64_t>(i);
  }
  const EnvShadingSamples gathered =
      GatherEnvShading(tracer, origins, normals, streams, vertex_radiance, view_count, env, irradiance);
  out.rays_traced = gathered.rays_traced;

  // Replace the splat, fading back to it over the band's outer feather_px steps.
  Eigen::Vector3d log_ratio_sum = Eigen::Vector3d::Zero();
  size_t ratio_count = 0;
  for (Eigen::Index k = 0; k < n; ++k) {
    const int i = band[static_cast<size_t>(k)];
    const int x = i % w, y = i / w, d = steps[static_cast<size_t>(i)];
    const float weight =
        std::min(1.0f, static_cast<float>(options.band_px + 1 - d) / static_cast<float>(options.feather_px + 1));
    double splat_sum[3], gathered_sum[3];
    bool positive = true;
    for (int c = 0; c < 3; ++c) {
      const float sky = gathered.sky_shading(k, c), ind = gathered.indirect_shading(k, c);
      splat_sum[c] = static_cast<double>(l.sky_shading.at(x, y, c)) + l.indirect_shading.at(x, y, c);
      gathered_sum[c] = static_cast<double>(sky) + ind;
      positive &= splat_sum[c] > 1e-6 && gathered_sum[c] > 1e-6;
      l.sky_shading.at(x, y, c) = weight * sky + (1.0f - weight) * l.sky_shading.at(x, y, c);
      l.indirect_shading.at(x, y, c) = weight * ind + (1.0f - weight) * l.indirect_shading.at(x, y, c);
    }
    ++out.pixels;
    if (!positive) continue;  // a cavity's zero: no ratio to report
    for (int c = 0; c < 3; ++c) log_ratio_sum[c] += std::log(gathered_sum[c] / splat_sum[c]);
    ++ratio_count;
  }
  if (ratio_count > 0) out.mean_log_ratio = log_ratio_sum / static_cast<double>(ratio_count);
  DivideReflectance(radiance, l, &l.reflectance);
  out.message = Format("S_env gathered at ", out.pixels, " band px (", irradiance.rays_per_vertex,
                       " rays each); gathered / splat mean log ratio ", out.mean_log_ratio[0], " / ",
                       out.mean_log_ratio[1], " / ", out.mean_log_ratio[2]);
  return out;
}

}  // namespace sunshift
