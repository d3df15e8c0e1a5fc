#include "lighting/atmosphere.h"

#include <algorithm>
#include <cmath>

#include <Eigen/Geometry>
#include <tbb/parallel_for.h>

#include "core/error.h"
#include "lighting/frame.h"

namespace sunshift {
namespace {

constexpr double kPi = 3.14159265358979323846;
// Bruneton & Neyret 2008, §4: Earth and atmosphere radii, scale heights, sea-level coefficients.
constexpr double kEarthRadiusM = 6360e3;
constexpr double kTopRadiusM = 6420e3;
constexpr double kRayleighScaleHeightM = 8000.0;
constexpr double kMieScaleHeightM = 1200.0;
constexpr double kRayleighAt440PerM = 33.1e-6;  // β_R ∝ λ⁻⁴: (5.8, 13.5, 33.1)e-6 at 680/550/440 nm
constexpr double kMieScatteringPerM = 21e-6;    // β_M at a = 1, grey
constexpr double kMieExtinctionRatio = 1.0 / 0.9;  // β_M,ext = β_M / 0.9 (single-scattering albedo 0.9)
constexpr double kMieAsymmetry = 0.76;             // g

constexpr int kWavelengths = 34;  // 390, 400, ..., 720 nm
double WavelengthNm(int i) { return 390.0 + 10.0 * i; }

// One lobe of the Wyman, Sloan & Shirley 2013 fit: a Gaussian with different widths on each side.
double Lobe(double wavelength, double centre, double left, double right) {
  const double t = (wavelength - centre) / (wavelength < centre ? left : right);
  return std::exp(-0.5 * t * t);
}

// Per wavelength: β_R and the linear sRGB of a unit spectral sample (CIE 1931 x̄ȳz̄ by Wyman et
// al. 2013's multi-lobe fit, then the XYZ → linear sRGB matrix), normalised so that a flat unit
// spectrum has luminance 1.
struct Spectrum {
  double rayleigh[kWavelengths];
  Eigen::Vector3d rgb[kWavelengths];
  Spectrum() {
    Eigen::Matrix3d srgb_from_xyz;
    // clang-format off
    srgb_from_xyz << 3.2404542, -1.5371385, -0.4985314,
                    -0.9692660,  1.8760108,  0.0415560,
                     0.0556434, -0.2040259,  1.0572252;
    // clang-format on
    double luminance = 0.0;
    for (int i = 0; i < kWavelengths; ++i) {
      const double l = WavelengthNm(i);
      const Eigen::Vector3d xyz(
          1.056 * Lobe(l, 599.8, 37.9, 31.0) + 0.362 * Lobe(l, 442.0, 16.0, 26.7) - 0.065 * Lobe(l, 501.1, 20.4, 26.2),
          0.821 * Lobe(l, 568.8, 46.9, 40.5) + 0.286 * Lobe(l, 530.9, 16.3, 31.1),
          1.217 * Lobe(l, 437.0, 11.8, 36.0) + 0.681 * Lobe(l, 459.0, 26.0, 13.8));
      luminance += xyz.y();
      rgb[i] = srgb_from_xyz * xyz;
      rayleigh[i] = kRayleighAt440PerM * std::pow(440.0 / l, 4.0);
    }
    for (Eigen::Vector3d& c : rgb) c /= luminance;  // > 0: ȳ is positive
  }
};

const Spectrum& SpectrumTable() {
  static const Spectrum spectrum;
  return spectrum;
}

double RayleighPhase(double nu) { return 3.0 * (1.0 + nu * nu) / (16.0 * kPi); }

// Cornette & Shanks 1992: a Henyey–Greenstein lobe with Rayleigh's (1 + ν²) that integrates to 1.
double MiePhase(double nu) {
  const double g = kMieAsymmetry, g2 = g * g;
  const double base = 1.0 + g2 - 2.0 * g * nu;  // ≥ (1 − g)² > 0
  return 3.0 * (1.0 - g2) * (1.0 + nu * nu) / (8.0 * kPi * (2.0 + g2) * base * std::sqrt(base));
}

Eigen::Vector3d UnitOrThrow(const Eigen::Vector3d& v, const char* what) {
  const double n = v.norm();
  if (!std::isfinite(n) || !(n > 0.0))
    throw Error(Format("atmosphere sky: ", what, " must be a finite non-zero vector, got (", v.x(), ", ", v.y(),
                       ", ", v.z(), ")"));
  return v / n;
}

void CheckQuadrature(const AtmosphereQuadrature& q) {
  if (q.view_steps < 1 || q.sun_steps < 1 || q.view_steps > 4096 || q.sun_steps > 4096)
    throw Error(Format("atmosphere sky: quadrature steps must be in [1, 4096], got view ", q.view_steps,
                       " and sun ", q.sun_steps));
}

// Distance from a point at radius r along a ray with cos(zenith) mu to the top of the atmosphere.
double DistanceToTop(double r, double mu) {
  const double discriminant = r * r * (mu * mu - 1.0) + kTopRadiusM * kTopRadiusM;  // > 0 for r < top
  return std::max(0.0, -r * mu + std::sqrt(std::max(discriminant, 0.0)));
}

// Optical depth per unit density (∫ρ_R, ∫ρ_M) from `point` towards the sun; false when the Earth
// blocks the sun there.
bool SunDepths(const Eigen::Vector3d& point, const Eigen::Vector3d& sun, int steps, double* rayleigh, double* mie) {
  const double r = point.norm();
  const double mu = point.dot(sun) / r;
  // The ray hits the Earth when it points below the geometric horizon of this point.
  if (mu < 0.0 && r * r * (mu * mu - 1.0) + kEarthRadiusM * kEarthRadiusM >= 0.0) return false;
  const double length = DistanceToTop(r, mu);
  *rayleigh = *mie = 0.0;
  for (int j = 0; j < steps; ++j) {
    const double u = (j + 0.5) / steps;
    const double t = length * u * u, dt = 2.0 * length * u / steps;
    const double h = std::max(0.0, (point + t * sun).norm() - kEarthRadiusM);
    *rayleigh += std::exp(-h / kRayleighScaleHeightM) * dt;
    *mie += std::exp(-h / kMieScaleHeightM) * dt;
  }
  return true;
}

// Observer on the ground at the origin of a frame with z = up; the direction with cos θ < 0
// replaced by the horizon direction of the same azimuth.
Eigen::Vector3d LocalDirection(const Eigen::Vector3d& d_world, const Eigen::Matrix3d& world_from_local) {
  Eigen::Vector3d d = world_from_local.transpose() * d_world;
  if (d.z() >= 0.0) return d;
  d.z() = 0.0;
  const double n = d.norm();
  return n > 1e-12 ? Eigen::Vector3d(d / n) : Eigen::Vector3d::UnitX();
}

}  // namespace

AtmospherePaths::AtmospherePaths(const std::vector<Eigen::Vector3d>& directions,
                                 const Eigen::Vector3d& sun_direction, const Eigen::Vector3d& up,
                                 const AtmosphereQuadrature& quadrature) {
  CheckQuadrature(quadrature);
  const Eigen::Vector3d up_unit = UnitOrThrow(up, "up");
  const Eigen::Vector3d sun_world = UnitOrThrow(sun_direction, "sun direction");
  if (sun_world.dot(up_unit) < 0.0)
    throw Error(Format("atmosphere sky: the sun is below the horizon (sun·up = ", sun_world.dot(up_unit),
                       "); the clear-sky model needs a sun at or above the horizon"));
  const Eigen::Matrix3d frame = FrameWithUp(up_unit);
  const Eigen::Vector3d sun = frame.transpose() * sun_world;
  const Eigen::Vector3d observer(0.0, 0.0, kEarthRadiusM);
  const int n = quadrature.view_steps;
  const Spectrum& spectrum = SpectrumTable();
  steps_per_path_ = n;
  paths_ = directions.size();
  steps_.resize(paths_ * static_cast<size_t>(n));
  // Checked before the parallel loop: an exception must not leave it.
  for (const Eigen::Vector3d& d : directions) UnitOrThrow(d, "direction");
  // Each path is independent and written to its own slots: deterministic under any scheduling.
  tbb::parallel_for(size_t(0), paths_, [&](size_t i) {
    const Eigen::Vector3d d = LocalDirection(directions[i].normalized(), frame);
    const double nu = std::clamp(d.dot(sun), -1.0, 1.0);
    const double phase_r = RayleighPhase(nu), phase_m = MiePhase(nu);
    const double length = DistanceToTop(kEarthRadiusM, d.z());
    double view_rayleigh = 0.0, view_mie = 0.0;  // ∫ρ from the observer to the previous sample's end
    for (int k = 0; k < n; ++k) {
      const double u = (k + 0.5) / n;
      const double t = length * u * u, dt = 2.0 * length * u / n;
      const Eigen::Vector3d point = observer + t * d;
      const double h = std::max(0.0, point.norm() - kEarthRadiusM);
      const double rho_r = std::exp(-h / kRayleighScaleHeightM), rho_m = std::exp(-h / kMieScaleHeightM);
      Step& step = steps_[i * n + k];
      step.rayleigh.setZero();
      step.mie.setZero();
      double sun_r = 0.0, sun_m = 0.0;
      const bool lit = SunDepths(point, sun, quadrature.sun_steps, &sun_r, &sun_m);
      // Midpoint: half of this sample's own segment lies between the observer and the point.
      const double rayleigh_depth = view_rayleigh + 0.5 * rho_r * dt + sun_r;
      step.mie_depth = view_mie + 0.5 * rho_m * dt + sun_m;
      view_rayleigh += rho_r * dt;
      view_mie += rho_m * dt;
      if (!lit) continue;
      for (int l = 0; l < kWavelengths; ++l) {
        const double transmittance = std::exp(-spectrum.rayleigh[l] * rayleigh_depth);
        step.rayleigh += (transmittance * spectrum.rayleigh[l] * rho_r * dt * phase_r) * spectrum.rgb[l];
        step.mie += (transmittance * rho_m * dt * phase_m) * spectrum.rgb[l];
      }
    }
  });
}

Eigen::Vector3d AtmospherePaths::Radiance(size_t i, double aerosol_density) const {
  SUNSHIFT_CHECK(i < size());
  if (!(aerosol_density >= kMinAerosolDensity && aerosol_density <= kMaxAerosolDensity))
    throw Error(Format("atmosphere sky: aerosol density ", aerosol_density, " is outside [", kMinAerosolDensity,
                       ", ", kMaxAerosolDensity, "] (relative to the standard clear sky)"));
  const double beta_m = aerosol_density * kMieScatteringPerM;
  const double beta_m_ext = beta_m * kMieExtinctionRatio;
  Eigen::Vector3d radiance = Eigen::Vector3d::Zero();
  const Step* step = &steps_[i * steps_per_path_];
  for (int k = 0; k < steps_per_path_; ++k, ++step)
    radiance += std::exp(-beta_m_ext * step->mie_depth) * (step->rayleigh + beta_m * step->mie);
  // The colour matching can leave a channel slightly negative only where the sky is near black.
  return radiance.cwiseMax(0.0);
}

Eigen::Vector3d AtmosphereSkyRgb(const Eigen::Vector3d& direction, const Eigen::Vector3d& sun_direction,
                                 const Eigen::Vector3d& up, double aerosol_density,
                                 const AtmosphereQuadrature& quadrature) {
  const AtmospherePaths paths({direction}, sun_direction, up, quadrature);
  return paths.Radiance(0, aerosol_density);
}

}  // namespace sunshift
