// A physically based clear sky for the part of the dome no photo sees (stage 2, environment):
// single scattering by air molecules (Rayleigh) and aerosols (Mie) in a spherical, exponentially
// stratified atmosphere, integrated numerically along the view ray (Nishita et al. 1993; constants
// of Bruneton & Neyret 2008). Why not only Perez/Preetham: on the bundled courtyard the observed sky
// covers the lowest ~30° of the dome, and Preetham fitted even to the whole true dome is 20–40 %
// too dark near the sun (issue 4): its circumsolar term cannot follow a real aerosol forward lobe.
//
// Model, per wavelength λ (390–720 nm every 10 nm), view direction d, sun direction s, ν = d·s:
//   L_λ(d) = ∫₀^t_top T_λ(0→p) · T_λ(p→sun) · (β_R(λ) ρ_R(h) P_R(ν) + a·β_M ρ_M(h) P_M(ν)) dt,
//   T_λ = exp(−β_R(λ) ∫ρ_R − a·β_M/0.9 ∫ρ_M),  ρ_X(h) = exp(−h / H_X),  β_R ∝ λ⁻⁴,
// for a flat unit sun spectrum, then XYZ by the CIE 1931 matching functions (the analytic fit of
// Wyman, Sloan & Shirley 2013) and linear sRGB as in the Preetham model. Per-channel wavelengths
// instead of the spectrum were measured worse on the courtyard's true sky (whole-dome fit rms
// relative residual 0.071 against 0.049): a channel's Rayleigh term is dominated by its short end.
// The fit's per-channel scale k absorbs the solar spectrum and the camera's exposure. P_R = 3(1+ν²)/(16π); P_M = Cornette–Shanks with g = 0.76. `a` is the aerosol
// density relative to Bruneton's standard clear sky (β_M = 21e-6 /m at sea level, vertical
// aerosol optical depth 0.025 at a = 1; real clear skies are 0.05–0.3, a = 2–12): the one shape
// parameter the fit searches. Not modelled: multiple scattering, ozone, ground reflection, clouds.
#pragma once

#include <Eigen/Core>
#include <vector>

namespace sunshift {

constexpr double kMinAerosolDensity = 0.01;  // relative to the standard clear sky (a = 1)
constexpr double kMaxAerosolDensity = 40.0;  // vertical aerosol optical depth ≈ 1.1: haze

// The quadrature: a view ray of view_steps midpoint samples at t = t_top·u² (dense near the
// observer, where the air is densest; a horizontal ray crosses ~900 km), each with a sun ray of
// sun_steps samples likewise. AtmosphereSky.QuadratureConverges bounds the error of the defaults.
struct AtmosphereQuadrature {
  int view_steps = 48;
  int sun_steps = 16;
};

// The radiance towards `direction` (linear RGB, unit sun irradiance, per sr). Directions at or
// below the horizon get the horizon's value. Throws Error for zero or non-finite vectors, a sun
// below the horizon, or an aerosol density outside [kMinAerosolDensity, kMaxAerosolDensity].
Eigen::Vector3d AtmosphereSkyRgb(const Eigen::Vector3d& direction, const Eigen::Vector3d& sun_direction,
                                 const Eigen::Vector3d& up, double aerosol_density,
                                 const AtmosphereQuadrature& quadrature = {});

// The same model for many directions and one sun, with everything that does not depend on the
// aerosol density (path geometry, optical depths per unit density) computed once, so the fit can
// re-evaluate all samples at a new density cheaply: the Mie term is grey, so the spectrum's
// Rayleigh transmittance and the colour conversion fold into two RGB vectors per step.
// Memory: 7 × view_steps doubles per direction.
class AtmospherePaths {
 public:
  AtmospherePaths(const std::vector<Eigen::Vector3d>& directions, const Eigen::Vector3d& sun_direction,
                  const Eigen::Vector3d& up, const AtmosphereQuadrature& quadrature = {});
  size_t size() const { return paths_; }
  // Radiance of direction i (as AtmosphereSkyRgb) at the given aerosol density.
  Eigen::Vector3d Radiance(size_t i, double aerosol_density) const;

 private:
  struct Step {
    double mie_depth;             // ∫ρ_M along observer → point → sun (metres of sea-level aerosol)
    Eigen::Vector3d rayleigh;     // RGB of Σ_λ T_R,λ β_R(λ) ρ_R dt P_R (0 where the Earth hides the sun)
    Eigen::Vector3d mie;          // RGB of Σ_λ T_R,λ ρ_M dt P_M, to be times a·β_M·T_M
  };
  int steps_per_path_ = 0;
  size_t paths_ = 0;
  std::vector<Step> steps_;  // paths_ × steps_per_path_
};

}  // namespace sunshift
