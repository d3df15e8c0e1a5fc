#include "relight/relight.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <sstream>

#include "core/error.h"
#include "lighting/sky_model.h"

namespace sunshift {
namespace {

constexpr double kPi = 3.14159265358979323846;

// ∫ f_c(d; ω) max(0, up·d) dω_d over the upper hemisphere: midpoint rule on a (θ, φ) grid. The
// Perez distribution is smooth apart from the circumsolar peak, which 32 × 64 cells resolve to
// well under 1 % (RelightWeights.SkyWeightIgnoresAzimuth checks the grid against rotations).
Eigen::Vector3d HorizontalSkyIrradiance(const LightingModel& model, const Eigen::Vector3d& sun) {
  constexpr int kTheta = 32, kPhi = 64;
  const Eigen::Vector3d up = model.up.normalized();
  Eigen::Vector3d tangent = up.unitOrthogonal(), bitangent = up.cross(tangent);
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  const double d_theta = 0.5 * kPi / kTheta, d_phi = 2.0 * kPi / kPhi;
  for (int i = 0; i < kTheta; ++i) {
    const double theta = (i + 0.5) * d_theta;
    const double weight = std::cos(theta) * std::sin(theta) * d_theta * d_phi;
    for (int j = 0; j < kPhi; ++j) {
      const double phi = (j + 0.5) * d_phi;
      const Eigen::Vector3d d = std::sin(theta) * (std::cos(phi) * tangent + std::sin(phi) * bitangent) +
                                std::cos(theta) * up;
      sum += weight * PreethamSkyRgb(d, sun, up, model.turbidity);
    }
  }
  return sum;
}

double Ratio(double numerator, double denominator) {
  return denominator > 1e-12 && std::isfinite(numerator / denominator) ? numerator / denominator : 1.0;
}

std::string Vec3(const Eigen::Vector3d& v) {
  std::ostringstream s;
  s.precision(4);
  s << "(" << v.x() << ", " << v.y() << ", " << v.z() << ")";
  return s.str();
}

}  // namespace

double RelativeAirMass(double elevation_rad) {
  if (!(elevation_rad > 0.0))
    throw Error(Format("relight: the sun is ", elevation_rad * 180.0 / kPi,
                       "° from the horizon; a new sun must be above it"));
  const double h_deg = std::min(elevation_rad, 0.5 * kPi) * 180.0 / kPi;
  return 1.0 / (std::sin(h_deg * kPi / 180.0) + 0.50572 * std::pow(h_deg + 6.07995, -1.6364));
}

Eigen::Vector3d AtmosphericOpticalDepth(double turbidity) {
  const double t = std::clamp(std::isfinite(turbidity) ? turbidity : 3.5, kMinSkyTurbidity, kMaxSkyTurbidity);
  const double beta = 0.04608 * t - 0.04586, alpha = 1.3;
  const Eigen::Vector3d lambda(0.610, 0.550, 0.465);  // µm, R G B
  Eigen::Vector3d tau;
  for (int c = 0; c < 3; ++c) {
    const double l2 = 1.0 / (lambda[c] * lambda[c]), l4 = l2 * l2;
    tau[c] = 0.008569 * l4 * (1.0 + 0.0113 * l2 + 0.00013 * l4) + beta * std::pow(lambda[c], -alpha);
  }
  return tau;
}

double SunElevation(const LightingModel& model, const Eigen::Vector3d& direction) {
  const double n = direction.norm(), u = model.up.norm();
  if (!(n > 0.0) || !(u > 0.0) || !std::isfinite(n)) throw Error("relight: the sun direction must be a non-zero, finite vector");
  return std::asin(std::clamp(direction.dot(model.up) / (n * u), -1.0, 1.0));
}

RelightWeightModel::RelightWeightModel(const LightingModel& model) : model_(model) {
  elevation_ = SunElevation(model_, model_.sun_direction);
  if (!(elevation_ > 0.0)) throw Error("relight: the photographed sun is below the horizon in out/lighting.json");
  model_.sun_direction.normalize();
  model_.up.normalize();
  if (model_.sky_fitted) sky_irradiance_ = HorizontalSkyIrradiance(model_, model_.sun_direction);
}

RelightWeights RelightWeightModel::Derive(const Eigen::Vector3d& new_sun, SunRadiance sun_radiance,
                                          std::string* description) const {
  const double h_new = SunElevation(model_, new_sun);
  if (!(h_new > 0.0))
    throw Error(Format("relight: the new sun is ", h_new * 180.0 / kPi,
                       "° above the horizon; it must be above it (elevation > 0)"));
  const Eigen::Vector3d omega_old = model_.sun_direction, omega_new = new_sun.normalized();
  std::ostringstream why;
  RelightWeights w;
  if (sun_radiance == SunRadiance::kAtmosphere) {
    const Eigen::Vector3d tau = AtmosphericOpticalDepth(model_.turbidity);
    const double m_old = RelativeAirMass(elevation_), m_new = RelativeAirMass(h_new);
    for (int c = 0; c < 3; ++c) w.sun[c] = std::exp(-tau[c] * (m_new - m_old));
    why << "w_sun " << Vec3(w.sun) << ": transmittance ratio, air mass " << m_old << " -> " << m_new << "; ";
  } else {
    why << "w_sun 1: fixed sun radiance; ";
  }
  if (model_.sky_fitted) {
    const Eigen::Vector3d& e_old = sky_irradiance_;
    const Eigen::Vector3d e_new = HorizontalSkyIrradiance(model_, omega_new);
    const Eigen::Vector3d& up = model_.up;
    for (int c = 0; c < 3; ++c) {
      w.sky[c] = Ratio(e_new[c], e_old[c]);
      const double g_old = model_.sun_color[c] * std::max(0.0, up.dot(omega_old)) + model_.sky_scale[c] * e_old[c] / kPi;
      const double g_new =
          w.sun[c] * model_.sun_color[c] * std::max(0.0, up.dot(omega_new)) + model_.sky_scale[c] * e_new[c] / kPi;
      w.indirect[c] = Ratio(g_new, g_old);
    }
    why << "w_sky " << Vec3(w.sky) << ": Preetham sky (T " << model_.turbidity
        << ") horizontal irradiance ratio; w_ind " << Vec3(w.indirect) << ": horizontal global irradiance ratio";
  } else {
    why << "w_sky 1, w_ind 1: no sky model was fitted (constant-sky fallback in stage 2)";
  }
  if (description) *description = why.str();
  return w;
}

RelightWeights DeriveRelightWeights(const LightingModel& model, const Eigen::Vector3d& new_sun, SunRadiance sun_radiance,
                                    std::string* description) {
  return RelightWeightModel(model).Derive(new_sun, sun_radiance, description);
}

EffectiveSunNormals MeasuredSunNormals(const Image& proxy_normal_world, const Mask& covered, const Image& sun_shading,
                                       const Eigen::Vector3d& sun_color, const Eigen::Vector3d& sun_direction,
                                       float tolerance) {
  const int w = proxy_normal_world.width(), h = proxy_normal_world.height();
  if (proxy_normal_world.channels() != 3 || !covered.SameSize(proxy_normal_world) || covered.channels() != 1 ||
      !sun_shading.SameSize(proxy_normal_world) || sun_shading.channels() != 3)
    throw InternalError("MeasuredSunNormals: normals, mask and sun shading differ in size or channels");
  EffectiveSunNormals out;
  out.normal_world = proxy_normal_world;
  const double color_norm2 = sun_color.squaredNorm();
  const double omega_norm = sun_direction.norm();
  // No sun colour or no direction: nothing to measure a cosine against; the proxy's normals stay.
  if (!(color_norm2 > 1e-12) || !std::isfinite(color_norm2) || !(omega_norm > 0.0) || !std::isfinite(omega_norm))
    return out;
  const Eigen::Vector3d omega = sun_direction / omega_norm;
  const Eigen::Vector3f omega_f = omega.cast<float>();
  for (int p = 0; p < w * h; ++p) {
    if (!covered.values()[static_cast<size_t>(p)]) continue;
    const float* s = sun_shading.data() + 3 * static_cast<size_t>(p);
    float* normal = out.normal_world.data() + 3 * static_cast<size_t>(p);
    Eigen::Map<Eigen::Vector3f> n_f(normal);
    if (!n_f.allFinite() || !(std::isfinite(s[0]) && std::isfinite(s[1]) && std::isfinite(s[2]))) continue;
    const double measured =
        std::clamp((s[0] * sun_color[0] + s[1] * sun_color[1] + s[2] * sun_color[2]) / color_norm2, 0.0, 1.0);
    // The same float cosine the proxy-only layers and the relighter compute.
    const float proxy_cosine = std::max(0.0f, n_f.dot(omega_f));
    if (std::abs(measured - proxy_cosine) <= tolerance) continue;
    const Eigen::Vector3d n = n_f.cast<double>().normalized();
    Eigen::Vector3d t = n - n.dot(omega) * omega;  // n's part across the sun direction
    const double t_norm = t.norm();
    t = t_norm > 1e-6 ? Eigen::Vector3d(t / t_norm) : omega.unitOrthogonal();  // n ∥ ±ω: any perpendicular
    const Eigen::Vector3d effective = measured * omega + std::sqrt(std::max(0.0, 1.0 - measured * measured)) * t;
    n_f = effective.cast<float>();
    out.changed.push_back(p);
  }
  return out;
}

NewSunShading NewSunShading::FromNormals(const Image& normal_world, const Eigen::Vector3d& sun_direction,
                                         const Eigen::Vector3d& sun_color) {
  NewSunShading s;
  s.image = &normal_world;
  s.kind = Kind::kNormals;
  s.direction = sun_direction;
  s.color = sun_color;
  return s;
}

NewSunShading NewSunShading::FromCosine(const Image& cosine, const Eigen::Vector3d& sun_color) {
  NewSunShading s;
  s.image = &cosine;
  s.kind = Kind::kCosine;
  s.color = sun_color;
  return s;
}

NewSunShading NewSunShading::Given(const Image& sun_shading) {
  NewSunShading s;
  s.image = &sun_shading;
  s.kind = Kind::kShading;
  return s;
}

RecombineCounts Recombine(const RecombineInputs& in, Image* out) {
  const Image& input = in.input;
  const int w = input.width(), h = input.height();
  const int sun_channels = in.sun.kind == NewSunShading::Kind::kCosine ? 1 : 3;
  auto fits = [&](const Image& image, int channels) { return input.SameSize(image) && image.channels() == channels; };
  if (!fits(input, 3) || !input.SameSize(in.covered) || !fits(in.reflectance, 3) || !fits(in.sky_shading, 3) ||
      !fits(in.indirect_shading, 3) || !fits(in.new_visibility, 1) || !in.sun.image || !fits(*in.sun.image, sun_channels))
    throw InternalError("Recombine: inputs differ in size or channels");
  if (out->width() != w || out->height() != h || out->channels() != 3) out->Resize(w, h, 3);
  const Eigen::Vector3f sun = in.weights.sun.cwiseProduct(in.sun.color).cast<float>();
  const Eigen::Vector3f sky = in.weights.sky.cast<float>(), indirect = in.weights.indirect.cast<float>();
  const Eigen::Vector3f omega = in.sun.direction.cast<float>();
  const NewSunShading::Kind kind = in.sun.kind;
  const uint8_t* covered = in.covered.data();
  const float* photo = input.data();
  const float* r = in.reflectance.data();
  const float* s_sky = in.sky_shading.data();
  const float* s_ind = in.indirect_shading.data();
  const float* v = in.new_visibility.data();
  const float* s_sun = in.sun.image->data();
  float* o = out->data();
  std::atomic<size_t> covered_count{0}, shadowed{0};
  tbb::parallel_for(tbb::blocked_range<int>(0, h, 8), [&](const tbb::blocked_range<int>& rows) {
    size_t local_covered = 0, local_shadowed = 0;
    for (size_t p = static_cast<size_t>(rows.begin()) * w, end = static_cast<size_t>(rows.end()) * w; p < end; ++p) {
      const size_t i = 3 * p;
      if (!covered[p]) {
        o[i] = photo[i];
        o[i + 1] = photo[i + 1];
        o[i + 2] = photo[i + 2];
        continue;
      }
      ++local_covered;
      local_shadowed += v[p] < 0.5f;
      Eigen::Vector3f direct;  // v' S_sun' / (w_sun L_sun), per channel
      if (kind == NewSunShading::Kind::kNormals) {
        const float cosine = s_sun[i] * omega.x() + s_sun[i + 1] * omega.y() + s_sun[i + 2] * omega.z();
        direct.setConstant(v[p] * std::max(0.0f, cosine));
      } else if (kind == NewSunShading::Kind::kCosine) {
        direct.setConstant(v[p] * s_sun[p]);
      } else {
        direct << v[p] * s_sun[i], v[p] * s_sun[i + 1], v[p] * s_sun[i + 2];
      }
      for (int c = 0; c < 3; ++c) {
        const float value = r[i + c] * (indirect[c] * s_ind[i + c] + sky[c] * s_sky[i + c] + direct[c] * sun[c]);
        o[i + c] = std::isfinite(value) ? value : 0.0f;
      }
    }
    covered_count += local_covered;
    shadowed += local_shadowed;
  });
  return {covered_count.load(), shadowed.load()};
}

}  // namespace sunshift
