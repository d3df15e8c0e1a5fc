#include "relight/relighter.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <atomic>
#include <cmath>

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
  Image v = visibility_(CheckedSun(sun_direction));
  if (!v.SameSize(inputs_.covered) || v.channels() != 1) throw InternalError("ViewRelighter: visibility has the wrong size");
  return v;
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
  const Eigen::Vector3d sun = CheckedSun(sun_direction);
  RelightResult result;
  result.weights = weight_model_.Derive(sun, sun_radiance, &result.weights_why);
  result.visibility = Visibility(sun);
  // One pass over the pixels, in parallel rows: out = R ⊙ (w_ind S_ind + w_sky S_sky + w_sun v' L_sun
  // max(0, n·ω')) on covered pixels (Recombine's formula), the photo elsewhere.
  const int w = width(), h = height();
  result.radiance = inputs_.photo;
  const Eigen::Vector3f omega = sun.cast<float>();
  const Eigen::Vector3f sun_rgb = result.weights.sun.cwiseProduct(model_.sun_color).cast<float>();
  const Eigen::Vector3f w_sky = result.weights.sky.cast<float>(), w_ind = result.weights.indirect.cast<float>();
  const uint8_t* covered = inputs_.covered.values().data();
  const float* normal = inputs_.normal_world.values().data();
  const float* v = result.visibility.values().data();
  const float* r = inputs_.layers.reflectance.values().data();
  const float* s_sky = inputs_.layers.sky_shading.values().data();
  const float* s_ind = inputs_.layers.indirect_shading.values().data();
  float* out = result.radiance.values().data();
  const size_t covered_count = static_cast<size_t>(std::count(inputs_.covered.values().begin(), inputs_.covered.values().end(), 1));
  std::atomic<size_t> shadow{0};
  tbb::parallel_for(tbb::blocked_range<int>(0, h), [&](const tbb::blocked_range<int>& rows) {
    size_t local_shadow = 0;
    for (int y = rows.begin(); y < rows.end(); ++y)
      for (size_t p = static_cast<size_t>(y) * w, end = p + w; p < end; ++p) {
        if (!covered[p]) continue;
        const float cosine = std::max(0.0f, Eigen::Map<const Eigen::Vector3f>(normal + 3 * p).dot(omega));
        const float direct = v[p] * cosine;
        local_shadow += v[p] < 0.5f;
        for (int c = 0; c < 3; ++c) {
          const size_t i = p * 3 + c;
          const float value = r[i] * (w_ind[c] * s_ind[i] + w_sky[c] * s_sky[i] + direct * sun_rgb[c]);
          out[i] = std::isfinite(value) ? value : 0.0f;  // a corrupt layer value never becomes a NaN pixel
        }
      }
    shadow += local_shadow;
  });
  result.shadow_fraction = covered_count ? static_cast<double>(shadow.load()) / covered_count : 0.0;
  RecolourSky(sun, &result.radiance);
  result.sky_pixels = sky_before_.empty() ? 0 : sky_pixels_.size();
  return result;
}

}  // namespace sunshift
