#include "relight/relighter.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <ctime>

#include "core/error.h"
#include "lighting/sky_model.h"

namespace sunshift {
namespace {

constexpr double kPi = 3.14159265358979323846;
// The sky-recolouring table: the upper hemisphere in (θ from the zenith, φ) cells. The ratio of
// two Perez skies is smooth, so a coarse table with bilinear lookup costs 2 × 2048 model
// evaluations per sun instead of two per sky pixel.
constexpr int kSkyTheta = 32, kSkyPhi = 64;
constexpr float kMaxSkyRatio = 20.0f;  // a sun moving behind the horizon's glare: no blow-up

struct SkyFrame {
  Eigen::Vector3d up, tangent, bitangent;
  explicit SkyFrame(const Eigen::Vector3d& u) : up(u.normalized()) {
    tangent = up.unitOrthogonal();
    bitangent = up.cross(tangent);
  }
  Eigen::Vector3d Direction(double theta, double phi) const {
    return std::sin(theta) * (std::cos(phi) * tangent + std::sin(phi) * bitangent) + std::cos(theta) * up;
  }
};

Eigen::Vector3d SkyCellDirection(const SkyFrame& frame, int i, int j) {
  return frame.Direction((i + 0.5) / kSkyTheta * 0.5 * kPi, (j + 0.5) / kSkyPhi * 2.0 * kPi);
}

// Wall and process-CPU milliseconds since the starts.
void Lap(std::chrono::steady_clock::time_point start, std::clock_t cpu_start, double* ms, double* cpu_ms) {
  *ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
  *cpu_ms = 1000.0 * static_cast<double>(std::clock() - cpu_start) / CLOCKS_PER_SEC;
}

}  // namespace

ViewRelighter::ViewRelighter(RelightViewInputs inputs, LightingModel model, VisibilityFunction visibility,
                             double sky_min_blue_fraction)
    : inputs_(std::move(inputs)), model_(std::move(model)), weight_model_(model_), visibility_(std::move(visibility)) {
  const Image& photo = inputs_.photo;
  const int w = photo.width(), h = photo.height();
  if (w != inputs_.camera.width() || h != inputs_.camera.height() || !photo.SameSize(inputs_.layers.reflectance) ||
      !inputs_.covered.SameSize(inputs_.layers.visibility) || !photo.SameSize(inputs_.normal_world) ||
      photo.channels() != 3 || inputs_.covered.width() != w || inputs_.covered.height() != h)
    throw InternalError("ViewRelighter: inputs of " + inputs_.name + " differ in size");
  if (!visibility_) throw InternalError("ViewRelighter: no visibility function");
  // Delta cosine: S_sun' from the normals that reproduce the layers' S_sun (MeasuredSunNormals).
  EffectiveSunNormals effective = MeasuredSunNormals(inputs_.normal_world, inputs_.covered, inputs_.layers.sun_shading,
                                                     model_.sun_color, model_.sun_direction);
  measured_.reserve(effective.changed.size());
  for (const int p : effective.changed)
    measured_.push_back({p, Eigen::Map<const Eigen::Vector3f>(inputs_.normal_world.data() + 3 * static_cast<size_t>(p)),
                         inputs_.layers.visibility.values()[static_cast<size_t>(p)]});
  inputs_.normal_world = std::move(effective.normal_world);
  // Sky pixels: not covered by the proxy, above the horizon, and blue by the environment stage's
  // detector (b >= r, b >= g, b / (r + g + b) >= threshold).
  const SkyFrame frame(model_.up);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      if (inputs_.covered.at(x, y)) continue;
      const float r = photo.at(x, y, 0), g = photo.at(x, y, 1), b = photo.at(x, y, 2);
      const float sum = r + g + b;
      if (!(sum > 1e-6f) || b < r || b < g || b / sum < sky_min_blue_fraction) continue;
      const auto ray = inputs_.camera.WorldRayFromImage({x + 0.5, y + 0.5});
      if (!ray) continue;
      const double cos_theta = ray->dot(frame.up);
      if (cos_theta <= 0.0) continue;
      const double theta = std::acos(std::min(1.0, cos_theta));
      double phi = std::atan2(ray->dot(frame.bitangent), ray->dot(frame.tangent));
      if (phi < 0) phi += 2.0 * kPi;
      sky_pixels_.push_back(y * w + x);
      sky_coordinates_.emplace_back(static_cast<float>(theta / (0.5 * kPi) * kSkyTheta - 0.5),
                                    static_cast<float>(phi / (2.0 * kPi) * kSkyPhi - 0.5));
    }
  if (model_.sky_fitted && !sky_pixels_.empty()) {
    sky_before_.resize(static_cast<size_t>(kSkyTheta) * kSkyPhi);
    const Eigen::Vector3d old_sun = model_.sun_direction.normalized();
    for (int i = 0; i < kSkyTheta; ++i)
      for (int j = 0; j < kSkyPhi; ++j)
        sky_before_[static_cast<size_t>(i) * kSkyPhi + j] =
            PreethamSkyRgb(SkyCellDirection(frame, i, j), old_sun, frame.up, model_.turbidity).cast<float>();
  }
}

Eigen::Vector3d ViewRelighter::CheckedSun(const Eigen::Vector3d& sun_direction) const {
  const double n = sun_direction.norm();
  if (!std::isfinite(n) || !(n > 0.0)) throw Error("relight: the sun direction must be a non-zero, finite vector");
  const Eigen::Vector3d sun = sun_direction / n;
  const double elevation = SunElevation(model_, sun);
  if (!(elevation > 0.0))
    throw Error(Format("relight: the new sun is ", elevation * 180.0 / kPi,
                       "° above the horizon; it must be above it (elevation > 0)"));
  return sun;
}

RelightWeights ViewRelighter::Weights(const Eigen::Vector3d& sun_direction, SunRadiance sun_radiance,
                                      std::string* why) const {
  return weight_model_.Derive(CheckedSun(sun_direction), sun_radiance, why);
}

Image ViewRelighter::Visibility(const Eigen::Vector3d& sun_direction) const {
  Image v;
  ComputeVisibility(CheckedSun(sun_direction), &v, nullptr);
  return v;
}

void ViewRelighter::ComputeVisibility(const Eigen::Vector3d& sun, Image* visibility, NewSunStats* stats) const {
  visibility_(sun, visibility, stats);
  if (!visibility->SameSize(inputs_.covered) || visibility->channels() != 1)
    throw InternalError("ViewRelighter: visibility has the wrong size");
  // Attached by the proxy, not by the measured surface: the layers' v (see MeasuredPixel).
  const Eigen::Vector3f omega = sun.cast<float>();
  for (const MeasuredPixel& m : measured_) {
    const float* n = inputs_.normal_world.data() + 3 * static_cast<size_t>(m.pixel);
    if (m.proxy_normal.dot(omega) > kGrazingSunCosine) continue;  // the visibility function traced it
    visibility->values()[static_cast<size_t>(m.pixel)] =
        n[0] * omega.x() + n[1] * omega.y() + n[2] * omega.z() > 0.0f ? m.visibility : 0.0f;
  }
}

void ViewRelighter::RecolourSky(const Eigen::Vector3d& sun, Image* radiance) const {
  if (sky_before_.empty()) return;
  const SkyFrame frame(model_.up);
  std::vector<Eigen::Vector3f> table(static_cast<size_t>(kSkyTheta) * kSkyPhi);
  for (int i = 0; i < kSkyTheta; ++i)
    for (int j = 0; j < kSkyPhi; ++j) {
      const size_t cell = static_cast<size_t>(i) * kSkyPhi + j;
      const Eigen::Vector3d after = PreethamSkyRgb(SkyCellDirection(frame, i, j), sun, frame.up, model_.turbidity);
      Eigen::Vector3f ratio;
      for (int c = 0; c < 3; ++c) {
        const float before = sky_before_[cell][c];
        ratio[c] = before > 1e-9f ? std::min(kMaxSkyRatio, static_cast<float>(after[c] / before)) : 1.0f;
      }
      table[cell] = ratio;
    }
  for (size_t k = 0; k < sky_pixels_.size(); ++k) {
    // Bilinear: θ clamps at the zenith and the horizon rows, φ wraps around.
    const float ti = std::clamp(sky_coordinates_[k].x(), 0.0f, static_cast<float>(kSkyTheta - 1));
    const float tj = sky_coordinates_[k].y();
    const int i0 = std::min(static_cast<int>(ti), kSkyTheta - 2);
    const float fi = ti - i0;
    const float fj_floor = std::floor(tj);
    const float fj = tj - fj_floor;
    const int j0 = ((static_cast<int>(fj_floor) % kSkyPhi) + kSkyPhi) % kSkyPhi, j1 = (j0 + 1) % kSkyPhi;
    auto at = [&](int i, int j) { return table[static_cast<size_t>(i) * kSkyPhi + j]; };
    const Eigen::Vector3f ratio = (1 - fi) * ((1 - fj) * at(i0, j0) + fj * at(i0, j1)) +
                                  fi * ((1 - fj) * at(i0 + 1, j0) + fj * at(i0 + 1, j1));
    float* pixel = radiance->pixel(sky_pixels_[k] % radiance->width(), sky_pixels_[k] / radiance->width());
    for (int c = 0; c < 3; ++c) pixel[c] *= ratio[c];
  }
}

RelightResult ViewRelighter::Relight(const Eigen::Vector3d& sun_direction, SunRadiance sun_radiance) const {
  const auto start = std::chrono::steady_clock::now();
  const std::clock_t cpu_start = std::clock();
  const Eigen::Vector3d sun = CheckedSun(sun_direction);
  RelightResult result;
  RelightTimings& t = result.timings;
  ComputeVisibility(sun, &result.visibility, &t.visibility);
  Lap(start, cpu_start, &t.visibility_ms, &t.visibility_cpu_ms);

  const auto recombine_start = std::chrono::steady_clock::now();
  const std::clock_t recombine_cpu = std::clock();
  result.weights = weight_model_.Derive(sun, sun_radiance, &result.weights_why);
  const RecombineCounts counts =
      Recombine({inputs_.photo, inputs_.covered, inputs_.layers.reflectance, inputs_.layers.sky_shading,
                 inputs_.layers.indirect_shading, result.visibility,
                 NewSunShading::FromNormals(inputs_.normal_world, sun, model_.sun_color), result.weights},
                &result.radiance);
  result.shadow_fraction = counts.covered ? static_cast<double>(counts.shadowed) / counts.covered : 0.0;
  Lap(recombine_start, recombine_cpu, &t.recombine_ms, &t.recombine_cpu_ms);

  const auto sky_start = std::chrono::steady_clock::now();
  const std::clock_t sky_cpu = std::clock();
  RecolourSky(sun, &result.radiance);
  result.sky_pixels = sky_before_.empty() ? 0 : sky_pixels_.size();
  Lap(sky_start, sky_cpu, &t.sky_ms, &t.sky_cpu_ms);
  Lap(start, cpu_start, &t.total_ms, &t.total_cpu_ms);
  return result;
}

}  // namespace sunshift
