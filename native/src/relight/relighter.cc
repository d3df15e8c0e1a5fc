#include "relight/relighter.h"

#include <algorithm>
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

}  // namespace

ViewRelighter::ViewRelighter(RelightViewInputs inputs, LightingModel model, VisibilityFunction visibility,
                             double sky_min_blue_fraction)
    : inputs_(std::move(inputs)), model_(std::move(model)), visibility_(std::move(visibility)) {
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
  return DeriveRelightWeights(model_, CheckedSun(sun_direction), sun_radiance, why);
}

Image ViewRelighter::Visibility(const Eigen::Vector3d& sun_direction) const {
  Image v = visibility_(CheckedSun(sun_direction));
  if (!v.SameSize(inputs_.covered) || v.channels() != 1) throw InternalError("ViewRelighter: visibility has the wrong size");
  return v;
}

void ViewRelighter::RecolourSky(const Eigen::Vector3d& sun, Image* radiance) const {
  if (!model_.sky_fitted || sky_pixels_.empty()) return;
  const SkyFrame frame(model_.up);
  const Eigen::Vector3d old_sun = model_.sun_direction.normalized();
  std::vector<Eigen::Vector3f> table(static_cast<size_t>(kSkyTheta) * kSkyPhi);
  for (int i = 0; i < kSkyTheta; ++i)
    for (int j = 0; j < kSkyPhi; ++j) {
      const Eigen::Vector3d d = frame.Direction((i + 0.5) / kSkyTheta * 0.5 * kPi, (j + 0.5) / kSkyPhi * 2.0 * kPi);
      const Eigen::Vector3d before = PreethamSkyRgb(d, old_sun, frame.up, model_.turbidity);
      const Eigen::Vector3d after = PreethamSkyRgb(d, sun, frame.up, model_.turbidity);
      Eigen::Vector3f ratio;
      for (int c = 0; c < 3; ++c)
        ratio[c] = before[c] > 1e-9 ? std::min(kMaxSkyRatio, static_cast<float>(after[c] / before[c])) : 1.0f;
      table[static_cast<size_t>(i) * kSkyPhi + j] = ratio;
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
  result.weights = DeriveRelightWeights(model_, sun, sun_radiance, &result.weights_why);
  result.visibility = Visibility(sun);
  const int w = width(), h = height();
  Image cosine(w, h, 1, 0.0f);
  const Eigen::Vector3f omega = sun.cast<float>();
  size_t covered = 0, shadow = 0;
  for (size_t p = 0; p < cosine.pixel_count(); ++p) {
    if (!inputs_.covered.values()[p]) continue;
    const float c = Eigen::Map<const Eigen::Vector3f>(inputs_.normal_world.values().data() + 3 * p).dot(omega);
    cosine.values()[p] = std::max(0.0f, c);
    ++covered;
    shadow += result.visibility.values()[p] < 0.5f;
  }
  result.shadow_fraction = covered ? static_cast<double>(shadow) / covered : 0.0;
  result.radiance = Recombine(inputs_.photo, inputs_.covered, inputs_.layers, result.visibility, cosine,
                              model_.sun_color, result.weights);
  RecolourSky(sun, &result.radiance);
  result.sky_pixels = model_.sky_fitted ? sky_pixels_.size() : 0;
  // No NaN ever leaves: a non-finite layer value (a corrupt layers file) becomes 0.
  for (size_t i = 0; i < result.radiance.values().size(); ++i)
    if (!std::isfinite(result.radiance.values()[i])) result.radiance.values()[i] = 0.0f;
  return result;
}

}  // namespace sunshift
