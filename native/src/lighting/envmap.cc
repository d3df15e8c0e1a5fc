#include "lighting/envmap.h"

#include <algorithm>
#include <cmath>
#include <random>

#include "core/error.h"
#include "lighting/atmosphere.h"
#include "lighting/frame.h"

namespace sunshift {
namespace {

constexpr double kPi = 3.14159265358979323846;

}  // namespace

MainPlane FindMainPlane(const Mesh& mesh, const Eigen::Vector3d& up, const MainPlaneOptions& options) {
  const Eigen::Vector3d up_unit = up.normalized();
  const Points3f normals = TriangleNormals(mesh);
  const Eigen::Index n = mesh.triangles.rows();
  std::vector<Eigen::Vector3d> centroid(static_cast<size_t>(n));
  std::vector<double> area(static_cast<size_t>(n));
  double total_area = 0.0;
  for (Eigen::Index f = 0; f < n; ++f) {
    const Eigen::Vector3d a = mesh.vertices.row(mesh.triangles(f, 0)).cast<double>();
    const Eigen::Vector3d b = mesh.vertices.row(mesh.triangles(f, 1)).cast<double>();
    const Eigen::Vector3d c = mesh.vertices.row(mesh.triangles(f, 2)).cast<double>();
    centroid[f] = (a + b + c) / 3.0;
    area[f] = 0.5 * (b - a).cross(c - a).norm();
    total_area += area[f];
  }
  const Eigen::Vector3d lo = mesh.vertices.colwise().minCoeff().cast<double>().transpose();
  const Eigen::Vector3d hi = mesh.vertices.colwise().maxCoeff().cast<double>().transpose();
  const double tolerance = options.inlier_distance * std::max((hi - lo).norm(), 1e-9);
  const double min_cos = std::cos(options.max_tilt_deg * kPi / 180.0);

  // Candidate triangles: near-horizontal, facing up. Sampled by area so big floor faces win.
  std::vector<Eigen::Index> candidates;
  std::vector<double> weights;
  for (Eigen::Index f = 0; f < n; ++f) {
    const Eigen::Vector3d normal = normals.row(f).cast<double>().transpose();
    if (std::abs(normal.dot(up_unit)) >= min_cos && area[f] > 0.0) {
      candidates.push_back(f);
      weights.push_back(area[f]);
    }
  }
  MainPlane best;
  best.normal = up_unit;
  best.offset = up_unit.dot(lo.cwiseMin(hi));
  double best_area = 0.0;
  if (!candidates.empty() && total_area > 0.0) {
    std::mt19937_64 rng(options.seed);
    std::discrete_distribution<size_t> pick(weights.begin(), weights.end());
    for (int iteration = 0; iteration < options.iterations; ++iteration) {
      const Eigen::Index f = candidates[pick(rng)];
      Eigen::Vector3d normal = normals.row(f).cast<double>().transpose();
      if (normal.dot(up_unit) < 0) normal = -normal;
      const double offset = normal.dot(centroid[f]);
      double inliers = 0.0;
      for (Eigen::Index g : candidates)
        if (std::abs(normal.dot(centroid[g]) - offset) < tolerance) inliers += area[g];
      if (inliers > best_area) {
        best_area = inliers;
        best.normal = normal;
        best.offset = offset;
      }
    }
    // Refit the normal as the area-weighted mean of the inliers' normals (least-squares flavour).
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    for (Eigen::Index g : candidates) {
      Eigen::Vector3d normal = normals.row(g).cast<double>().transpose();
      if (normal.dot(up_unit) < 0) normal = -normal;
      if (std::abs(best.normal.dot(centroid[g]) - best.offset) < tolerance) sum += area[g] * normal;
    }
    if (sum.norm() > 0) best.normal = sum.normalized();
  }
  best.inlier_area_fraction = total_area > 0 ? best_area / total_area : 0.0;
  best.found = best.inlier_area_fraction >= 0.05;
  if (!best.found) {
    best.normal = up_unit;
    best.offset = up_unit.dot(lo);
  }
  return best;
}

int EnvironmentMap::TexelIndex(const Eigen::Vector3d& direction) const {
  const Eigen::Vector3d d = frame.transpose() * direction.normalized();
  const double theta = std::acos(std::clamp(d.z(), -1.0, 1.0));  // from the horizon normal
  const double phi = std::atan2(d.y(), d.x());                     // (-pi, pi]
  const int x = std::clamp(static_cast<int>((phi + kPi) / (2 * kPi) * width), 0, width - 1);
  const int y = std::clamp(static_cast<int>(theta / kPi * height), 0, height - 1);
  return y * width + x;
}

Eigen::Vector3d EnvironmentMap::Direction(int x, int y) const {
  const double phi = (x + 0.5) / width * 2 * kPi - kPi;
  const double theta = (y + 0.5) / height * kPi;
  const Eigen::Vector3d local(std::sin(theta) * std::cos(phi), std::sin(theta) * std::sin(phi), std::cos(theta));
  return frame * local;
}

void FillBelowHorizon(EnvironmentMap* env, const Eigen::Vector3d& fallback, const EnvMapOptions& options) {
  const int w = env->width, h = env->height;
  const size_t texels = static_cast<size_t>(w) * h;
  // Holes below the horizon: Laplace diffusion from the known texels below the horizon
  // (Gauss-Seidel, wrapping in azimuth), starting from their mean. The sky is not a boundary:
  // texels above the horizon are left out of the stencil (zero flux through the horizon), else
  // bright blue sky bleeds into the ground and into S_ind. Observed texels further below the
  // horizon than distant_ground_deg are not boundary either (they are overwritten): a pixel that
  // looks that steeply down past the proxy sees nearby ground through a hole of the proxy, not
  // distant surroundings (courtyard: lit paving, 0.45, against 0.19-0.30 for the grass beyond).
  std::vector<uint8_t> known(texels, 0);
  std::vector<uint8_t> below(static_cast<size_t>(h), 0);  // per row: texel centres below the horizon
  for (int y = 0; y < h; ++y) below[static_cast<size_t>(y)] = env->Direction(0, y).dot(env->frame.col(2)) <= 0.0;
  Eigen::Vector3d below_mean = Eigen::Vector3d::Zero();
  size_t below_known = 0, unknown = 0;
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const size_t t = static_cast<size_t>(y) * w + x;
      const double elevation_deg = std::asin(std::clamp(env->Direction(x, y).dot(env->frame.col(2)), -1.0, 1.0)) * 180.0 / kPi;
      known[t] = env->sky.at(x, y) || (env->observed.at(x, y) && elevation_deg > -options.distant_ground_deg);
      if (!known[t]) {
        ++unknown;
      } else if (env->Direction(x, y).dot(env->frame.col(2)) <= 0.0) {
        below_mean += Eigen::Map<const Eigen::Vector3f>(env->radiance.pixel(x, y)).cast<double>();
        ++below_known;
      }
    }
  below_mean = below_known > 0 ? Eigen::Vector3d(below_mean / below_known) : fallback;
  double scale = 0.0;
  for (float v : env->radiance.values()) scale += v;
  scale = std::max(scale / std::max<size_t>(1, env->radiance.values().size()), 1e-6);
  for (size_t t = 0; t < texels; ++t)
    if (!known[t])
      for (int c = 0; c < 3; ++c) env->radiance.values()[t * 3 + c] = static_cast<float>(below_mean[c]);
  env->diffusion_residual = 0.0;
  env->diffusion_iterations = 0;
  env->diffusion_converged = unknown == 0;
  if (unknown > 0) {
    for (env->diffusion_iterations = 0; env->diffusion_iterations < options.diffusion_max_iterations;) {
      ++env->diffusion_iterations;
      double max_change = 0.0;
      for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) {
          const size_t t = static_cast<size_t>(y) * w + x;
          if (known[t]) continue;
          const int xl = (x + w - 1) % w, xr = (x + 1) % w;
          const int yd = std::min(h - 1, y + 1);
          const int yu = below[static_cast<size_t>(std::max(0, y - 1))] ? std::max(0, y - 1) : y;
          for (int c = 0; c < 3; ++c) {
            float& v = env->radiance.at(x, y, c);
            const float next = 0.25f * (env->radiance.at(xl, y, c) + env->radiance.at(xr, y, c) +
                                        env->radiance.at(x, yu, c) + env->radiance.at(x, yd, c));
            max_change = std::max(max_change, static_cast<double>(std::abs(next - v)));
            v = next;
          }
        }
      env->diffusion_residual = max_change / scale;
      env->diffusion_converged = env->diffusion_residual < options.diffusion_tolerance;
      if (env->diffusion_converged) break;
    }
  }
}

EnvironmentMap BuildEnvironmentMap(const std::vector<View>& views, const std::vector<ViewMaps>& maps,
                                   const Eigen::Vector3d& sun_direction, const Eigen::Vector3d& horizon_normal,
                                   const EnvMapOptions& options, const Progress& progress) {
  if (options.width < 8 || options.height < 4 || options.width != 2 * options.height)
    throw Error(Format("environment map size must be 2H x H with H >= 4, got ", options.width, "x", options.height));
  EnvironmentMap env;
  env.width = options.width;
  env.height = options.height;
  env.frame = FrameWithUp(horizon_normal.normalized());
  const int w = env.width, h = env.height;
  const size_t texels = static_cast<size_t>(w) * h;
  std::vector<Eigen::Vector3d> sum(texels, Eigen::Vector3d::Zero());
  std::vector<int> count(texels, 0);

  // Project every photo pixel that the proxy does not cover along its viewing ray.
  for (size_t k = 0; k < views.size(); ++k) {
    progress.Report("environment", 0.5 * k / views.size());
    const View& view = views[k];
    for (int y = 0; y < view.camera.height(); ++y)
      for (int x = 0; x < view.camera.width(); ++x) {
        if (maps[k].triangle_id.at(x, y) >= 0 || !view.image.valid.at(x, y)) continue;
        const auto ray = view.camera.WorldRayFromImage({x + 0.5, y + 0.5});
        if (!ray) continue;
        const int t = env.TexelIndex(*ray);
        sum[t] += Eigen::Map<const Eigen::Vector3f>(view.image.rgb.pixel(x, y)).cast<double>();
        ++count[t];
      }
  }
  env.radiance.Resize(w, h, 3);
  env.sky.Resize(w, h, 1, 0);
  env.observed.Resize(w, h, 1, 0);
  std::vector<SkySample> sky_samples;
  Eigen::Vector3d sky_mean = Eigen::Vector3d::Zero();
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const size_t t = static_cast<size_t>(y) * w + x;
      if (count[t] == 0) continue;
      const Eigen::Vector3d value = sum[t] / count[t];
      for (int c = 0; c < 3; ++c) env.radiance.at(x, y, c) = static_cast<float>(value[c]);
      env.observed.at(x, y) = 1;
      ++env.observed_texels;
      const Eigen::Vector3d dir = env.Direction(x, y);
      const double total = value.sum();
      const bool above = dir.dot(env.frame.col(2)) > 0.0;
      const bool blue = value.z() >= value.x() && value.z() >= value.y() && total > 0 &&
                        value.z() / total > options.sky_min_blue_fraction;
      // The sun's disc and glare are not in the sky model: keep them out of the fit.
      const bool near_sun = dir.dot(sun_direction) > std::cos(options.sun_exclusion_deg * kPi / 180.0);
      if (above && blue && !near_sun) {
        env.sky.at(x, y) = 1;
        ++env.observed_sky_texels;
        const double solid_angle = std::sin((y + 0.5) / h * kPi);  // lat-long texel area
        sky_samples.push_back({dir, value, solid_angle});
        sky_mean += value;
      }
    }
  if (env.observed_sky_texels > 0) sky_mean /= static_cast<double>(env.observed_sky_texels);

  // Unseen sky above the horizon: the fitted Perez/Preetham sky, or the mean observed sky colour.
  env.sky_fit = FitSky(sky_samples, sun_direction, env.frame.col(2), options.sky_fit);
  // A fit that hit its iteration cap is still a usable sky; one without samples is not.
  const auto usable = [&](const SkyFit& fit) {
    return fit.samples_used >= options.sky_fit.min_samples && fit.scale.allFinite() && fit.scale.maxCoeff() > 0.0 &&
           std::isfinite(fit.turbidity);
  };
  env.sky_model_used = usable(env.sky_fit);
  // Second detector pass: the colour test misses the whitish sky near the horizon (on the
  // courtyard, 820 observed texels, 7.8 % of the upper hemisphere's solid angle, that the true sky
  // matches within 9 %). An observed texel above the horizon whose radiance agrees with the fitted
  // model in luminance and chromaticity is sky too; the model is then refitted on all of them.
  if (env.sky_model_used && options.sky_model_agreement > 1.0) {
    size_t added = 0;
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) {
        if (!env.observed.at(x, y) || env.sky.at(x, y)) continue;
        const Eigen::Vector3d dir = env.Direction(x, y);
        if (dir.dot(env.frame.col(2)) <= 0.0 ||
            dir.dot(sun_direction) > std::cos(options.sun_exclusion_deg * kPi / 180.0))
          continue;
        const Eigen::Vector3d value = Eigen::Map<const Eigen::Vector3f>(env.radiance.pixel(x, y)).cast<double>();
        const Eigen::Vector3d model =
            env.sky_fit.scale.cwiseProduct(PreethamSkyRgb(dir, sun_direction, env.frame.col(2), env.sky_fit.turbidity));
        const double total = value.sum(), model_total = model.sum();
        if (!(total > 0.0) || !(model_total > 0.0)) continue;
        const double ratio = total / model_total;
        const Eigen::Vector2d chroma(value.x() / total - model.x() / model_total, value.y() / total - model.y() / model_total);
        if (ratio < 1.0 / options.sky_model_agreement || ratio > options.sky_model_agreement ||
            chroma.norm() > options.sky_model_max_chroma_distance)
          continue;
        env.sky.at(x, y) = 1;
        ++added;
        sky_samples.push_back({dir, value, std::sin((y + 0.5) / h * kPi)});
      }
    env.model_detected_sky_texels = added;
    if (added > 0) {
      const SkyFit refit = FitSky(sky_samples, sun_direction, env.frame.col(2), options.sky_fit);
      if (usable(refit)) env.sky_fit = refit;
      env.observed_sky_texels += added;
    }
  }
  progress.Report("environment", 0.6);
  if (env.sky_model_used && options.unseen_sky == EnvMapOptions::UnseenSky::kAtmosphere) {
    env.atmosphere_fit = FitAtmosphereSky(sky_samples, sun_direction, env.frame.col(2), options.atmosphere_fit);
    env.atmosphere_used = env.atmosphere_fit.samples_used >= options.atmosphere_fit.min_samples &&
                          env.atmosphere_fit.scale.allFinite() && env.atmosphere_fit.scale.maxCoeff() > 0.0;
  }
  std::vector<int> unseen;  // texel indices of the unseen sky
  std::vector<Eigen::Vector3d> unseen_directions;
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      if (env.observed.at(x, y)) continue;
      const Eigen::Vector3d dir = env.Direction(x, y);
      if (dir.dot(env.frame.col(2)) <= 0.0) continue;
      unseen.push_back(y * w + x);
      unseen_directions.push_back(dir);
    }
  if (env.atmosphere_used) {
    const AtmospherePaths paths(unseen_directions, sun_direction, env.frame.col(2), options.atmosphere_fit.quadrature);
    for (size_t i = 0; i < unseen.size(); ++i) {
      const Eigen::Vector3d value =
          env.atmosphere_fit.scale.cwiseProduct(paths.Radiance(i, env.atmosphere_fit.aerosol_density));
      for (int c = 0; c < 3; ++c) env.radiance.values()[static_cast<size_t>(unseen[i]) * 3 + c] = static_cast<float>(std::max(0.0, value[c]));
    }
  } else {
    for (size_t i = 0; i < unseen.size(); ++i) {
      Eigen::Vector3d value = sky_mean;
      if (env.sky_model_used)
        value = env.sky_fit.scale.cwiseProduct(
            PreethamSkyRgb(unseen_directions[i], sun_direction, env.frame.col(2), env.sky_fit.turbidity));
      for (int c = 0; c < 3; ++c) env.radiance.values()[static_cast<size_t>(unseen[i]) * 3 + c] = static_cast<float>(std::max(0.0, value[c]));
    }
  }
  for (int t : unseen) env.sky.values()[static_cast<size_t>(t)] = 1;

  FillBelowHorizon(&env, 0.5 * sky_mean, options);
  progress.Report("environment", 1.0);
  return env;
}

}  // namespace sunshift
