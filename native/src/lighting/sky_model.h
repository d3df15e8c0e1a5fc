// The parametric sky of stage 2 (environment): the Perez et al. 1993 all-weather sky model with
// Preetham et al. 1999's turbidity mapping, and its fit to the visible sky pixels (thesis §3.2,
// eq. 3.4).
//
// Model (Preetham et al. 1999, appendix A.2), for each of Y, x, y:
//   F(θ, γ) = (1 + A·exp(B / cos θ)) · (1 + C·exp(D·γ) + E·cos²γ),  A..E linear in turbidity T,
//   value(p) = zenith(T, θ_s) · F(θ_p, γ_p) / F(0, θ_s),
// θ the angle to the zenith, γ the angle to the sun, θ_s the sun's zenith angle; xyY → XYZ →
// linear sRGB (Rec. 709 primaries, D65 white). Y is in kcd/m² (Preetham's zenith luminance).
//
// Fit (eq. 3.4): argmin over T and k of Σ_p w_p ‖k ⊙ f(θ_p, γ_p, T) − A_p‖² / ‖A_p‖².
//  - Relative residual: each sample is divided by its own ‖A_p‖², so the fit measures the error
//    as a fraction of the observed radiance. Sky radiance spans an order of magnitude between the
//    circumsolar region and the sky opposite the sun; an absolute residual lets the few brightest
//    pixels decide T. Log space would do the same but is undefined for the zero or slightly
//    negative values that noisy linear HDR pixels take; the weighting keeps k closed-form.
//  - k: for a given T, per channel the weighted linear least squares
//    k_c = Σ w' f_c A_c / Σ w' f_c² (w' = w / ‖A‖²), as the thesis solves "a linear system".
//  - T: a coarse scan of the objective over [min_turbidity, max_turbidity] (spacing scan_step,
//    plus initial_turbidity), then Brent's bounded 1-D minimisation (golden section + parabolic
//    steps) inside the two scan cells around the best scan point. The thesis runs fminsearch from
//    t₀ = 3.5. The scan is there because the objective is not unimodal in T: for partial skies with
//    a high sun, a second minimum at the upper bound T = 10 beside an interior one is common (in a
//    randomised check of 200 patches, 43 had two, a quarter of those with the global one at the
//    bound; FitSky.ScanFindsTheGlobalMinimum is such a sky), so a local search from 3.5 can stop in
//    the wrong valley; the ~35 extra evaluations are cheap. The bounds keep T where Preetham's
//    polynomials are valid; t₀ breaks ties.
#pragma once

#include <Eigen/Core>
#include <cstddef>
#include <string>
#include <vector>

#include "lighting/atmosphere.h"

namespace sunshift {

// Preetham's fits are valid for 1.7 ≤ T ≤ 10: below ~1.6 the luminance factor 1 + A_Y·exp(B_Y)
// turns negative and the model's zenith goes dark; above 10 the zenith luminance fit degrades.
constexpr double kMinSkyTurbidity = 1.7;
constexpr double kMaxSkyTurbidity = 10.0;
// cos θ used for directions at or below the horizon: the 1 / cos θ of the Perez gradation term has
// a pole there; clamping returns the (finite) horizon value for every direction below it.
constexpr double kSkyHorizonCos = 0.01;

// The unscaled model value towards `direction` (linear sRGB, Y in kcd/m²). Directions need not be
// unit length. Channels are clipped at 0: near a sun within ~1.5° of the horizon the model's
// chromaticity leaves the sRGB gamut (by up to 3 % of the largest channel). Throws Error for zero or
// non-finite vectors, a turbidity outside [kMinSkyTurbidity, kMaxSkyTurbidity], or a sun below the horizon
// (the model is a daylight model).
Eigen::Vector3d PreethamSkyRgb(const Eigen::Vector3d& direction, const Eigen::Vector3d& sun_direction,
                               const Eigen::Vector3d& up, double turbidity);

// One observed sky pixel of the environment map.
struct SkySample {
  Eigen::Vector3d direction;  // towards the sky, any length
  Eigen::Vector3d radiance;   // linear RGB, A_p in eq. 3.4
  double weight = 1;          // w_p, e.g. the solid angle of the env-map pixel
};

struct SkyFitOptions {
  double initial_turbidity = 3.5;           // clear sky, thesis §3.2 (Preetham et al. 1999)
  double min_turbidity = kMinSkyTurbidity;  // Preetham's valid range ...
  double max_turbidity = kMaxSkyTurbidity;  // ... (must lie inside it)
  double tolerance = 1e-4;                  // width in T of the final bracket of the minimum
  int max_iterations = 100;                 // Brent iterations after the scan
  double scan_step = 0.25;                  // spacing in T of the coarse scan (Sunshift's, not the thesis')
  size_t min_samples = 20;                  // fewer usable samples: converged = false, no fit
};

struct SkyFit {
  double turbidity = 0;                             // T
  Eigen::Vector3d scale = Eigen::Vector3d::Zero();  // k per channel: radiance = k ⊙ PreethamSkyRgb
  double rms_relative_residual = 0;  // √(Σ w‖k⊙f − A‖²/‖A‖² / Σ w); NaN if no fit
  int iterations = 0;                // Brent iterations (the scan is not counted)
  bool converged = false;            // bracket narrower than tolerance within the cap
  std::string message;               // what happened, for the report
  size_t samples_used = 0;           // samples that passed the checks of FitSky
};

// Fits T and k to the samples (eq. 3.4, see the file comment). Samples with a non-finite or zero
// direction, a direction at or below the horizon, non-finite radiance, a weight that is not
// positive and finite, or ‖A_p‖ below 1e-6 × the median ‖A‖ (relative weighting would let a black
// pixel dominate) are skipped; samples_used counts the rest. Fewer than min_samples usable samples:
// returns converged = false, turbidity = initial_turbidity, scale = 0, residual NaN and a message,
// so the caller can fall back to a constant sky. Hitting max_iterations: converged = false with the
// best T found. Throws Error for a sun below the horizon, zero or non-finite sun/up vectors, and
// invalid options. Deterministic.
SkyFit FitSky(const std::vector<SkySample>& samples, const Eigen::Vector3d& sun_direction,
              const Eigen::Vector3d& up, const SkyFitOptions& options = {});

// The physically based single-scattering sky of lighting/atmosphere.h fitted the same way (eq.
// 3.4 with the closed-form per-channel k), its shape parameter being the aerosol density a instead
// of Preetham's T: a scan over log10 a and Brent's method, as for T.
struct AtmosphereFitOptions {
  double initial_aerosol = 1.0;   // the standard clear sky (Bruneton & Neyret 2008)
  double min_aerosol = 0.03;      // nearly pure Rayleigh
  double max_aerosol = 30.0;      // vertical aerosol optical depth ≈ 0.8: haze, where single
                                  // scattering is no longer a fair model
  double tolerance = 1e-3;        // width in log10 a of the final bracket
  int max_iterations = 100;       // Brent iterations after the scan
  double scan_step = 0.125;       // in log10 a
  size_t min_samples = 20;
  AtmosphereQuadrature quadrature;
};

struct AtmosphereSkyFit {
  double aerosol_density = 0;                       // a, relative to the standard clear sky
  Eigen::Vector3d scale = Eigen::Vector3d::Zero();  // radiance = k ⊙ AtmosphereSkyRgb(a)
  double rms_relative_residual = 0;                 // as SkyFit's; NaN if no fit
  int iterations = 0;
  bool converged = false;
  std::string message;
  size_t samples_used = 0;
};

// Same sample checks, fallbacks and errors as FitSky. Deterministic.
AtmosphereSkyFit FitAtmosphereSky(const std::vector<SkySample>& samples, const Eigen::Vector3d& sun_direction,
                                  const Eigen::Vector3d& up, const AtmosphereFitOptions& options = {});

}  // namespace sunshift
