#include "lighting/sky_model.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>
#include <string>

#include "core/error.h"
#include "lighting/atmosphere.h"

namespace sunshift {
namespace {

constexpr double kPi = 3.14159265358979323846;

// A..E of one of the three Perez distributions (Y, x or y).
struct PerezCoefficients {
  double a, b, c, d, e;
};

// Everything of the model that depends on T and θ_s only, for channels Y, x, y in that order.
struct SkyState {
  PerezCoefficients perez[3];
  double zenith[3];         // Y_z (kcd/m²), x_z, y_z
  double normalisation[3];  // F(0, θ_s)
};

// F(θ, γ) = (1 + A·exp(B / cos θ)) · (1 + C·exp(D·γ) + E·cos²γ), Perez et al. 1993.
double Perez(const PerezCoefficients& k, double cos_theta, double gamma) {
  const double cos_gamma = std::cos(gamma);
  return (1.0 + k.a * std::exp(k.b / cos_theta)) *
         (1.0 + k.c * std::exp(k.d * gamma) + k.e * cos_gamma * cos_gamma);
}

// Preetham et al. 1999, appendix A.2: distribution coefficients (linear in T) and zenith values
// (polynomials in T and θ_s).
SkyState MakeSkyState(double t, double theta_sun) {
  SkyState s;
  s.perez[0] = {0.1787 * t - 1.4630, -0.3554 * t + 0.4275, -0.0227 * t + 5.3251, 0.1206 * t - 2.5771,
                -0.0670 * t + 0.3703};
  s.perez[1] = {-0.0193 * t - 0.2592, -0.0665 * t + 0.0008, -0.0004 * t + 0.2125, -0.0641 * t - 0.8989,
                -0.0033 * t + 0.0452};
  s.perez[2] = {-0.0167 * t - 0.2608, -0.0950 * t + 0.0092, -0.0079 * t + 0.2102, -0.0441 * t - 1.6537,
                -0.0109 * t + 0.0529};

  const double th = theta_sun, th2 = th * th, th3 = th2 * th, t2 = t * t;
  const double chi = (4.0 / 9.0 - t / 120.0) * (kPi - 2.0 * th);
  s.zenith[0] = (4.0453 * t - 4.9710) * std::tan(chi) - 0.2155 * t + 2.4192;
  s.zenith[1] = t2 * (0.00166 * th3 - 0.00375 * th2 + 0.00209 * th) +
                t * (-0.02903 * th3 + 0.06377 * th2 - 0.03202 * th + 0.00394) +
                (0.11693 * th3 - 0.21196 * th2 + 0.06052 * th + 0.25886);
  s.zenith[2] = t2 * (0.00275 * th3 - 0.00610 * th2 + 0.00317 * th) +
                t * (-0.04214 * th3 + 0.08970 * th2 - 0.04153 * th + 0.00516) +
                (0.15346 * th3 - 0.26756 * th2 + 0.06670 * th + 0.26688);
  for (int i = 0; i < 3; ++i) {
    s.normalisation[i] = Perez(s.perez[i], 1.0, th);
    // Positive for every T in [1.7, 10] and θ_s in [0, π/2]; the callers check that range.
    SUNSHIFT_CHECK(s.normalisation[i] > 0.0);
  }
  SUNSHIFT_CHECK(s.zenith[0] > 0.0 && s.zenith[2] > 0.0);
  return s;
}

// xyY → XYZ → linear sRGB (IEC 61966-2-1 matrix: Rec. 709 primaries, D65 white).
Eigen::Vector3d LinearSrgbFromXyy(double x, double y, double luminance) {
  SUNSHIFT_CHECK(y > 0.0);  // the model's y stays near 0.3 over its valid range
  const Eigen::Vector3d xyz(x * luminance / y, luminance, (1.0 - x - y) * luminance / y);
  Eigen::Matrix3d m;
  // clang-format off
  m << 3.2404542, -1.5371385, -0.4985314,
      -0.9692660, 1.8760108, 0.0415560,
       0.0556434, -0.2040259, 1.0572252;
  // clang-format on
  return m * xyz;
}

// Model value for a direction with cos θ already clamped to ≥ kSkyHorizonCos and γ in [0, π].
Eigen::Vector3d Evaluate(const SkyState& s, double cos_theta, double gamma) {
  double v[3];
  for (int i = 0; i < 3; ++i) v[i] = s.zenith[i] * Perez(s.perez[i], cos_theta, gamma) / s.normalisation[i];
  // Clip to the sRGB gamut: only a sun within ~1.5° of the horizon seen within a few degrees gives
  // a chromaticity outside it (a negative channel of up to 3 % of the largest, at T = 1.7).
  return LinearSrgbFromXyy(v[1], v[2], v[0]).cwiseMax(0.0);
}

Eigen::Vector3d UnitOrThrow(const Eigen::Vector3d& v, const char* what) {
  const double n = v.norm();
  if (!std::isfinite(n) || !(n > 0.0))
    throw Error(Format("sky model: ", what, " must be a finite non-zero vector, got (", v.x(), ", ", v.y(),
                       ", ", v.z(), ")"));
  return v / n;
}

double AngleBetweenUnit(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return std::acos(std::clamp(a.dot(b), -1.0, 1.0));
}

// Sun zenith angle θ_s; Error below the horizon: Preetham's model is a daylight model.
double SunZenithOrThrow(const Eigen::Vector3d& sun_unit, const Eigen::Vector3d& up_unit) {
  const double sin_elevation = sun_unit.dot(up_unit);
  if (sin_elevation < 0.0)
    throw Error(Format("sky model: the sun is below the horizon (elevation ",
                       std::asin(std::max(sin_elevation, -1.0)) * 180.0 / kPi,
                       " deg); the Preetham sky needs a sun at or above the horizon"));
  return std::acos(std::min(sin_elevation, 1.0));
}

// A validated sample with its geometry precomputed.
struct PreparedSample {
  Eigen::Vector3d direction;  // unit
  double cos_theta;          // clamped to kSkyHorizonCos
  double gamma;              // angle to the sun, radians
  Eigen::Vector3d radiance;  // A_p
  double weight;             // w_p
  double relative_weight;    // w_p / ‖A_p‖²
};

struct Objective {
  double value = 0;  // Σ w' ‖k ⊙ f − A‖²
  Eigen::Vector3d scale = Eigen::Vector3d::Zero();
};

// Eq. 3.4 for given model values f_p (one per sample) with the closed-form k.
Objective ScaledObjective(const std::vector<PreparedSample>& samples, const std::vector<Eigen::Vector3d>& model) {
  Eigen::Vector3d numerator = Eigen::Vector3d::Zero(), denominator = Eigen::Vector3d::Zero();
  for (size_t i = 0; i < samples.size(); ++i) {
    numerator += samples[i].relative_weight * model[i].cwiseProduct(samples[i].radiance);
    denominator += samples[i].relative_weight * model[i].cwiseProduct(model[i]);
  }
  Objective result;
  for (int c = 0; c < 3; ++c)
    result.scale[c] =
        denominator[c] > std::numeric_limits<double>::min() ? numerator[c] / denominator[c] : 0.0;
  // The residual is summed directly, not as Σ w'A² − k·Σ w'fA: that difference cancels
  // catastrophically near an exact fit, where the search needs the objective most precisely.
  for (size_t i = 0; i < samples.size(); ++i)
    result.value += samples[i].relative_weight *
                    (result.scale.cwiseProduct(model[i]) - samples[i].radiance).squaredNorm();
  return result;
}

// Eq. 3.4 at a fixed T with the closed-form k.
Objective EvaluateObjective(const std::vector<PreparedSample>& samples, double turbidity, double theta_sun,
                            std::vector<Eigen::Vector3d>& model_buffer) {
  const SkyState state = MakeSkyState(turbidity, theta_sun);
  model_buffer.resize(samples.size());
  for (size_t i = 0; i < samples.size(); ++i)
    model_buffer[i] = Evaluate(state, samples[i].cos_theta, samples[i].gamma);
  return ScaledObjective(samples, model_buffer);
}

void ValidateOptions(const SkyFitOptions& o) {
  if (!(o.min_turbidity >= kMinSkyTurbidity && o.max_turbidity <= kMaxSkyTurbidity &&
        o.min_turbidity < o.max_turbidity))
    throw Error(Format("SkyFitOptions: need ", kMinSkyTurbidity,
                       " <= min_turbidity < max_turbidity <= ", kMaxSkyTurbidity,
                       " (Preetham's valid range), got ", o.min_turbidity, " and ", o.max_turbidity));
  if (!(o.initial_turbidity >= o.min_turbidity && o.initial_turbidity <= o.max_turbidity))
    throw Error(Format("SkyFitOptions: initial_turbidity ", o.initial_turbidity, " is outside [",
                       o.min_turbidity, ", ", o.max_turbidity, "]"));
  if (!(o.tolerance > 0.0 && std::isfinite(o.tolerance)))
    throw Error(Format("SkyFitOptions: tolerance must be positive, got ", o.tolerance));
  if (o.max_iterations < 1)
    throw Error(Format("SkyFitOptions: max_iterations must be at least 1, got ", o.max_iterations));
  // At most 10⁴ scan points: a smaller step is a typo, not a finer fit (Brent refines anyway).
  if (!(o.scan_step > 0.0 && (o.max_turbidity - o.min_turbidity) / o.scan_step <= 1e4))
    throw Error(Format("SkyFitOptions: scan_step must be positive and at least 1e-4 of the range, got ",
                       o.scan_step));
  if (o.min_samples < 1) throw Error("SkyFitOptions: min_samples must be at least 1");
}

// Usable samples: finite, positive weight, above the horizon, not black (see FitSky).
std::vector<PreparedSample> PrepareSamples(const std::vector<SkySample>& samples, const Eigen::Vector3d& sun,
                                           const Eigen::Vector3d& u) {
  std::vector<PreparedSample> prepared;
  prepared.reserve(samples.size());
  for (const SkySample& sample : samples) {
    const double n = sample.direction.norm();
    if (!std::isfinite(n) || !(n > 0.0) || !sample.radiance.allFinite() ||
        !(sample.weight > 0.0 && std::isfinite(sample.weight)))
      continue;
    const Eigen::Vector3d d = sample.direction / n;
    const double cos_theta = d.dot(u);
    const double radiance_sq = sample.radiance.squaredNorm();
    if (!(cos_theta > 0.0) || !(radiance_sq > 0.0)) continue;
    prepared.push_back({d, std::max(cos_theta, kSkyHorizonCos), AngleBetweenUnit(d, sun), sample.radiance,
                        sample.weight, sample.weight / radiance_sq});
  }
  if (!prepared.empty()) {
    std::vector<double> norms;
    norms.reserve(prepared.size());
    for (const PreparedSample& p : prepared) norms.push_back(p.radiance.norm());
    std::nth_element(norms.begin(), norms.begin() + norms.size() / 2, norms.end());
    const double radiance_floor = 1e-6 * norms[norms.size() / 2];
    prepared.erase(std::remove_if(prepared.begin(), prepared.end(),
                                  [radiance_floor](const PreparedSample& p) {
                                    return p.radiance.norm() < radiance_floor;
                                  }),
                   prepared.end());
  }
  return prepared;
}

// What both sky fits start from: unit sun and up, a sun at or above the horizon (Error below),
// the usable samples and their weight sum, and the message of a fit skipped for too few samples.
struct FitInputs {
  Eigen::Vector3d sun, up;              // unit
  double theta_sun = 0;                 // sun zenith angle, radians
  std::vector<PreparedSample> samples;
  double weight_sum = 0;                // Σ w_p: > 0 whenever samples is not empty (weights > 0)
  std::string skipped;                  // non-empty: fewer than min_samples usable; the fit's message
};

FitInputs PrepareFit(const std::vector<SkySample>& samples, const Eigen::Vector3d& sun_direction,
                     const Eigen::Vector3d& up, size_t min_samples, const char* fit_name, const char* fallback) {
  FitInputs in;
  in.sun = UnitOrThrow(sun_direction, "sun direction");
  in.up = UnitOrThrow(up, "up");
  in.theta_sun = SunZenithOrThrow(in.sun, in.up);
  in.samples = PrepareSamples(samples, in.sun, in.up);
  if (in.samples.size() < min_samples)
    in.skipped = Format(fit_name, " skipped: ", in.samples.size(), " usable sky samples of ", samples.size(),
                        ", at least ", min_samples, " needed", fallback);
  for (const PreparedSample& p : in.samples) in.weight_sum += p.weight;
  return in;
}

struct Minimum {
  double x = 0;
  int iterations = 0;      // Brent iterations
  bool converged = false;  // bracket narrower than the tolerance within the cap
  double bracket = 0;      // final bracket width
  size_t scan_points = 0;
};

// Coarse scan of f over [lo, hi] (spacing scan_step, plus x0), then Brent's bounded minimisation
// in the two scan cells around the best scan point (see the file comment of sky_model.h).
Minimum ScanThenBrent(const std::function<double(double)>& objective, double lo, double hi, double x0,
                      double scan_step, double tolerance, int max_iterations) {
  // Coarse scan: a uniform grid over the bounds plus x₀. Visited in order of distance from x₀ and
  // replaced only by a strictly lower value, so a flat objective keeps x₀.
  const int cells = std::max(1, static_cast<int>(std::ceil((hi - lo) / scan_step)));
  std::vector<double> grid;
  for (int i = 0; i <= cells; ++i) grid.push_back(i == cells ? hi : lo + (hi - lo) * i / cells);
  grid.push_back(x0);
  std::sort(grid.begin(), grid.end());
  grid.erase(std::unique(grid.begin(), grid.end()), grid.end());
  std::vector<double> values(grid.size());
  for (size_t i = 0; i < grid.size(); ++i) values[i] = objective(grid[i]);
  std::vector<size_t> order(grid.size());
  for (size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::stable_sort(order.begin(), order.end(),
                   [&](size_t a, size_t b) { return std::abs(grid[a] - x0) < std::abs(grid[b] - x0); });
  size_t best = order[0];
  for (size_t i : order)
    if (values[i] < values[best]) best = i;
  // Brent's minimisation (Brent 1973, ch. 5) on the two scan cells around the best scan point,
  // started from it: parabolic steps through the three best points, golden-section steps when the
  // parabola is not trusted. Stops when the bracket [a, b] is narrower than the tolerance.
  constexpr double kGolden = 0.3819660112501051;  // (3 − √5) / 2
  double a = grid[best == 0 ? 0 : best - 1];
  double b = grid[best + 1 < grid.size() ? best + 1 : best];
  double x = grid[best], w = x, v = x;
  double fx = values[best], fw = fx, fv = fx;
  double step = 0, previous_step = 0;
  int iterations = 0;
  bool converged = false;
  while (true) {
    const double middle = 0.5 * (a + b);
    const double tol1 = 0.25 * tolerance + 1e-12 * std::abs(x);
    const double tol2 = 2.0 * tol1;
    if (std::abs(x - middle) <= tol2 - 0.5 * (b - a)) {
      converged = true;
      break;
    }
    if (iterations >= max_iterations) break;
    bool golden = true;
    if (std::abs(previous_step) > tol1) {
      const double r = (x - w) * (fx - fv);
      double q = (x - v) * (fx - fw);
      double p = (x - v) * q - (x - w) * r;
      q = 2.0 * (q - r);
      if (q > 0.0) p = -p;
      q = std::abs(q);
      // Accept the parabola's minimum only if it lies inside the bracket and the step shrinks
      // (|p/q| < half the step before last); q > 0 then, so the division is safe.
      if (std::abs(p) < std::abs(0.5 * q * previous_step) && p > q * (a - x) && p < q * (b - x)) {
        previous_step = step;
        step = p / q;
        const double trial = x + step;
        if (trial - a < tol2 || b - trial < tol2) step = middle > x ? tol1 : -tol1;
        golden = false;
      }
    }
    if (golden) {
      previous_step = x >= middle ? a - x : b - x;
      step = kGolden * previous_step;
    }
    // The bracket lies inside the bounds; the clamp only guards the last ulp.
    const double trial =
        std::clamp(std::abs(step) >= tol1 ? x + step : x + (step > 0 ? tol1 : -tol1), lo, hi);
    const double f_trial = objective(trial);
    ++iterations;
    if (f_trial <= fx) {
      (trial >= x ? a : b) = x;
      v = w, fv = fw;
      w = x, fw = fx;
      x = trial, fx = f_trial;
    } else {
      (trial < x ? a : b) = trial;
      if (f_trial <= fw || w == x) {
        v = w, fv = fw;
        w = trial, fw = f_trial;
      } else if (f_trial <= fv || v == x || v == w) {
        v = trial, fv = f_trial;
      }
    }
  }

  Minimum result;
  result.x = x;
  result.iterations = iterations;
  result.converged = converged;
  result.bracket = b - a;
  result.scan_points = grid.size();
  return result;
}

}  // namespace

Eigen::Vector3d PreethamSkyRgb(const Eigen::Vector3d& direction, const Eigen::Vector3d& sun_direction,
                               const Eigen::Vector3d& up, double turbidity) {
  if (!(turbidity >= kMinSkyTurbidity && turbidity <= kMaxSkyTurbidity))
    throw Error(Format("sky model: turbidity ", turbidity, " is outside Preetham's valid range [",
                       kMinSkyTurbidity, ", ", kMaxSkyTurbidity, "]"));
  const Eigen::Vector3d d = UnitOrThrow(direction, "direction");
  const Eigen::Vector3d s = UnitOrThrow(sun_direction, "sun direction");
  const Eigen::Vector3d u = UnitOrThrow(up, "up");
  const double theta_sun = SunZenithOrThrow(s, u);
  const SkyState state = MakeSkyState(turbidity, theta_sun);
  return Evaluate(state, std::max(d.dot(u), kSkyHorizonCos), AngleBetweenUnit(d, s));
}

SkyFit FitSky(const std::vector<SkySample>& samples, const Eigen::Vector3d& sun_direction,
              const Eigen::Vector3d& up, const SkyFitOptions& options) {
  ValidateOptions(options);
  const FitInputs in = PrepareFit(samples, sun_direction, up, options.min_samples, "sky fit",
                                  "; fall back to a constant sky");
  const std::vector<PreparedSample>& prepared = in.samples;
  const double theta_sun = in.theta_sun;

  SkyFit fit;
  fit.samples_used = prepared.size();
  fit.turbidity = options.initial_turbidity;
  if (!in.skipped.empty()) {
    fit.rms_relative_residual = std::numeric_limits<double>::quiet_NaN();
    fit.message = in.skipped;
    return fit;
  }

  std::vector<Eigen::Vector3d> buffer;
  auto objective = [&](double t) { return EvaluateObjective(prepared, t, theta_sun, buffer).value; };
  const double lo = options.min_turbidity, hi = options.max_turbidity;
  const Minimum m = ScanThenBrent(objective, lo, hi, options.initial_turbidity, options.scan_step,
                                  options.tolerance, options.max_iterations);
  const double x = m.x;
  const Objective at_best = EvaluateObjective(prepared, x, theta_sun, buffer);
  fit.turbidity = x;
  fit.scale = at_best.scale;
  fit.rms_relative_residual = std::sqrt(at_best.value / in.weight_sum);  // weight_sum > 0: weights > 0
  fit.iterations = m.iterations;
  fit.converged = m.converged;
  if (m.converged) {
    fit.message = Format("turbidity ", x, " from a ", m.scan_points, "-point scan and ", m.iterations,
                         " Brent iterations on ", prepared.size(), " samples; rms relative residual ",
                         fit.rms_relative_residual);
    if (x - lo <= options.tolerance)
      fit.message += Format(" (at the lower bound ", lo, ": the sky looks clearer than that)");
    else if (hi - x <= options.tolerance)
      fit.message += Format(" (at the upper bound ", hi, ": the sky looks hazier than that)");
  } else {
    fit.message = Format("sky fit stopped after max_iterations = ", options.max_iterations,
                         " Brent iterations with a bracket of width ", m.bracket, " > tolerance ",
                         options.tolerance, "; best turbidity ", x);
  }
  return fit;
}

AtmosphereSkyFit FitAtmosphereSky(const std::vector<SkySample>& samples, const Eigen::Vector3d& sun_direction,
                                  const Eigen::Vector3d& up, const AtmosphereFitOptions& options) {
  if (!(options.min_aerosol >= kMinAerosolDensity && options.max_aerosol <= kMaxAerosolDensity &&
        options.min_aerosol < options.max_aerosol && options.initial_aerosol >= options.min_aerosol &&
        options.initial_aerosol <= options.max_aerosol))
    throw Error(Format("AtmosphereFitOptions: need ", kMinAerosolDensity, " <= min_aerosol <= initial_aerosol <= ",
                       "max_aerosol <= ", kMaxAerosolDensity, ", got ", options.min_aerosol, ", ",
                       options.initial_aerosol, ", ", options.max_aerosol));
  if (!(options.tolerance > 0.0 && std::isfinite(options.tolerance)) || options.max_iterations < 1 ||
      !(options.scan_step > 0.0 && options.scan_step <= 1.0) || options.min_samples < 1)
    throw Error(Format("AtmosphereFitOptions: need tolerance > 0, max_iterations >= 1, 0 < scan_step <= 1 and ",
                       "min_samples >= 1, got ", options.tolerance, ", ", options.max_iterations, ", ",
                       options.scan_step, ", ", options.min_samples));
  const FitInputs in = PrepareFit(samples, sun_direction, up, options.min_samples, "atmosphere sky fit", "");
  const std::vector<PreparedSample>& prepared = in.samples;

  AtmosphereSkyFit fit;
  fit.samples_used = prepared.size();
  fit.aerosol_density = options.initial_aerosol;
  if (!in.skipped.empty()) {
    fit.rms_relative_residual = std::numeric_limits<double>::quiet_NaN();
    fit.message = in.skipped;
    return fit;
  }
  std::vector<Eigen::Vector3d> directions;
  directions.reserve(prepared.size());
  for (const PreparedSample& p : prepared) directions.push_back(p.direction);
  const AtmospherePaths paths(directions, in.sun, in.up, options.quadrature);
  std::vector<Eigen::Vector3d> model(prepared.size());
  // The search runs in log10 a: the sky's shape changes by similar amounts per factor of density.
  auto objective_at = [&](double log_a) {
    const double a = std::pow(10.0, log_a);
    for (size_t i = 0; i < prepared.size(); ++i) model[i] = paths.Radiance(i, a);
    return ScaledObjective(prepared, model);
  };
  const double lo = std::log10(options.min_aerosol), hi = std::log10(options.max_aerosol);
  const Minimum m =
      ScanThenBrent([&](double log_a) { return objective_at(log_a).value; }, lo, hi,
                    std::log10(options.initial_aerosol), options.scan_step, options.tolerance, options.max_iterations);
  const Objective at_best = objective_at(m.x);
  // pow of a bracketed log stays inside the bounds up to rounding: clamp for the range check.
  fit.aerosol_density = std::clamp(std::pow(10.0, m.x), options.min_aerosol, options.max_aerosol);
  fit.scale = at_best.scale;
  fit.rms_relative_residual = std::sqrt(at_best.value / in.weight_sum);  // weight_sum > 0: weights > 0
  fit.iterations = m.iterations;
  fit.converged = m.converged;
  fit.message = Format(m.converged ? "aerosol density " : "atmosphere sky fit hit max_iterations; best aerosol density ",
                       fit.aerosol_density, " (x standard clear sky) from a ", m.scan_points, "-point scan and ",
                       m.iterations, " Brent iterations on ", prepared.size(), " samples; rms relative residual ",
                       fit.rms_relative_residual);
  if (m.x - lo <= options.tolerance) fit.message += " (at the lower bound)";
  else if (hi - m.x <= options.tolerance) fit.message += " (at the upper bound)";
  return fit;
}

}  // namespace sunshift
