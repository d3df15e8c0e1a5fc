// Stage 9's shading (DESIGN.md, thesis 4.1.3 and Algorithm 1):
//   out = R ⊙ (w_ind ⊙ S_ind + w_sky ⊙ S_sky + w_sun ⊙ v' · S_sun'),   S_sun' = L_sun · max(0, n·ω')
// with n the layers' effective normal (MeasuredSunNormals: the proxy's unless stage 6 measured S_sun)
// and the weights for a new sun ω', derived from the atmosphere instead of Algorithm 1's clock
// arithmetic (whose time differences do not even have consistent units). All weights are per
// channel and equal 1 for ω' = ω, so relighting with the photographed sun returns the photo.
//
//  - w_sun: the sun's radiance after the atmosphere, relative to the photographed one. Beer–Lambert
//    along the air mass m(h) of Kasten & Young 1989, m = 1 / (sin h + 0.50572 (h° + 6.07995)^-1.6364),
//    with per-channel optical depth τ_c = Rayleigh τ_R(λ_c) + aerosol τ_A(λ_c):
//      τ_R(λ) = 0.008569 λ^-4 (1 + 0.0113 λ^-2 + 0.00013 λ^-4)      (λ in µm; Hansen & Travis 1974)
//      τ_A(λ) = β λ^-α, α = 1.3, β = 0.04608 T − 0.04586           (Preetham et al. 1999, T turbidity)
//    at λ = 0.610, 0.550, 0.465 µm for R, G, B:  w_sun,c = exp(−τ_c (m(h') − m(h))).
//    The sun dims and reddens towards the horizon — Algorithm 1's intent, from physics. The per-pixel
//    cosine max(0, n·ω') is in S_sun', not in w_sun (Algorithm 1 had no normals; we do).
//  - w_sky: horizontal sky irradiance of the fitted Perez/Preetham sky (turbidity T from stage 2)
//    for ω' over that for ω, per channel: E_c(ω) = ∫ f_c(d; ω) max(0, up·d) dω_d. The fitted scale k
//    cancels. This replaces Algorithm 1's "(1, α, 0.8α)" reddening with the model the decomposition
//    fitted; it reddens and darkens the sky as the sun sets. (The single-scattering atmosphere that
//    fills the unseen sky was measured here too: on the courtyard it lowered the GT-layer bound by
//    0.5 / 0.2 dB at el−15 / el+15 and sunshift by 0.06 / 0.05 dB. The weight that is off is w_ind,
//    below: bench/relight_weights.py fits the weights the GT renders call for.)
//  - w_ind: indirect light is sun and sky light bounced once by the surroundings, so it follows the
//    horizontal global irradiance: w_ind,c = G_c(ω') / G_c(ω), G_c = w_sun,c L_sun,c max(0, up·ω)
//    + k_c E_c(ω) / π (shading units: irradiance / π). On the courtyard this is too sensitive: the
//    w_ind that best explains the GT renders from GT layers is 0.89 at el−15 (this gives 0.71) and
//    1.00 at el+15 (1.21). A horizontal receiver stands for the ground only; the walls the courtyard's
//    indirect light comes from gain sun as it lowers. The mean over the proxy's area or the view's
//    pixels of v·max(0, n·ω) moves like the horizontal one (0.66–0.72 at el−15), so no global
//    exposure fixes it; and the GT-optimal w_ind lowers sunshift's relit PSNR there (31.03 → 30.88 dB
//    at c6822af): its layers' errors, not the weights, limit it.
//  - Sky pixels of the photo are recoloured by the model's radiance ratio f(d; ω') / f(d; ω) in
//    their own direction d (thesis: "change their colour near the horizon").
// Without a fitted sky (stage 2 fell back to a constant sky) w_sky = w_ind = 1 and sky pixels keep
// their colour; the report says so.
#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

#include "core/image.h"
#include "geometry/normal_filter.h"
#include "intrinsic/layers.h"
#include "relight/caster.h"

namespace sunshift {

struct RelightWeights {
  Eigen::Vector3d sun = Eigen::Vector3d::Ones();       // w_sun
  Eigen::Vector3d sky = Eigen::Vector3d::Ones();       // w_sky
  Eigen::Vector3d indirect = Eigen::Vector3d::Ones();  // w_ind
};

// What the decomposition measured about the light (out/lighting.json).
struct LightingModel {
  Eigen::Vector3d sun_direction = Eigen::Vector3d::UnitZ();  // photographed sun, unit
  Eigen::Vector3d sun_color = Eigen::Vector3d::Ones();       // L_sun
  Eigen::Vector3d up = Eigen::Vector3d::UnitZ();             // horizon normal (the main plane's)
  bool sky_fitted = false;                                   // false: constant-sky fallback
  double turbidity = 3.5;
  Eigen::Vector3d sky_scale = Eigen::Vector3d::Zero();       // k: sky radiance = k ⊙ PreethamSkyRgb
  NormalFilterOptions proxy_normals;                         // how decompose computed the proxy's normals
  // The fused caster's lit vote as decompose ran it (FusionOptions::lit_vote and, for kNarrow, its
  // narrow_* parameters; the rest of the options stay the defaults).
  FusionOptions fusion;
};

// How the sun's own radiance follows its elevation.
enum class SunRadiance {
  kAtmosphere,  // Beer–Lambert through the air mass (the real sun: default)
  kFixed,       // w_sun = 1: a lamp of constant colour and strength (e.g. the GT renders' Sun lamp)
};

// Air mass relative to the zenith for a sun `elevation_rad` above the horizon (Kasten & Young
// 1989): 1 at the zenith, ≈ 38 at the horizon. Throws Error below the horizon.
double RelativeAirMass(double elevation_rad);

// τ_c for turbidity T (clamped to Preetham's [1.7, 10]).
Eigen::Vector3d AtmosphericOpticalDepth(double turbidity);

// Weights for new suns, with what depends only on the photographed sun (its sky irradiance)
// computed once: an interactive relight derives weights on every turn of the lamp.
class RelightWeightModel {
 public:
  // Throws Error if the photographed sun is at or below the horizon.
  explicit RelightWeightModel(const LightingModel& model);
  // Throws Error (naming the elevation) if `new_sun` is at or below the horizon. `description`, if
  // given, receives how each weight was derived.
  RelightWeights Derive(const Eigen::Vector3d& new_sun, SunRadiance sun_radiance, std::string* description = nullptr) const;

 private:
  LightingModel model_;
  double elevation_ = 0;
  Eigen::Vector3d sky_irradiance_ = Eigen::Vector3d::Zero();  // E_c(ω) of the photographed sun
};

// RelightWeightModel(model).Derive(new_sun, ...).
RelightWeights DeriveRelightWeights(const LightingModel& model, const Eigen::Vector3d& new_sun, SunRadiance sun_radiance,
                                    std::string* description = nullptr);

// Elevation of a direction above the model's horizon, radians (negative below it).
double SunElevation(const LightingModel& model, const Eigen::Vector3d& direction);

// Delta cosine: the normals S_sun' is taken from. Stage 6 may measure a pixel's sun shading where
// the proxy's normal is wrong (PixelLayersOptions::estimate_facing_away_sun: labelled-lit pixels
// the proxy turns away from the sun), so S_sun = L_sun · c with c ≠ max(0, n·ω). Recomputing
// S_sun' = L_sun · max(0, n·ω') from the proxy normal would throw c away (and mismatch R = I / S).
// Instead such a pixel gets the effective normal n_e nearest to n with n_e · ω = c: n turned about
// n × ω, in the plane of n and ω, n_e = c ω + sqrt(1 − c²) t / |t|, t = n − (n·ω) ω. S_sun' =
// L_sun · max(0, n_e · ω') then equals S_sun at ω' = ω and moves with the sun as a surface of that
// orientation would. c = (S_sun · L_sun) / |L_sun|² clamped to [0, 1] (stage 6 writes S_sun ∝
// L_sun). Pixels whose c is within `tolerance` of max(0, n·ω) keep n bit for bit (the proxy-only
// layers, every sun-facing pixel of the default decomposition).
struct EffectiveSunNormals {
  Image normal_world;        // 3 ch, unit where covered: n, or n_e where the layers measured another cosine
  std::vector<int> changed;  // pixel indices (y · width + x) that took n_e, ascending
};
EffectiveSunNormals MeasuredSunNormals(const Image& proxy_normal_world, const Mask& covered, const Image& sun_shading,
                                       const Eigen::Vector3d& sun_color, const Eigen::Vector3d& sun_direction,
                                       float tolerance = 1e-4f);

// S_sun' of the new sun per pixel, as Recombine takes it.
struct NewSunShading {
  // Stage 9: S_sun' = L_sun · max(0, n·ω') from the pixels' unit normals (3 ch) and ω'.
  static NewSunShading FromNormals(const Image& normal_world, const Eigen::Vector3d& sun_direction,
                                   const Eigen::Vector3d& sun_color);
  // S_sun' = L_sun · cosine, the cosine max(0, n·ω') given per pixel (1 ch).
  static NewSunShading FromCosine(const Image& cosine, const Eigen::Vector3d& sun_color);
  // S_sun' itself (3 ch), e.g. the GT renders' sun shading for the new sun.
  static NewSunShading Given(const Image& sun_shading);

  const Image* image = nullptr;  // normals, cosine or S_sun'
  enum class Kind { kNormals, kCosine, kShading } kind = Kind::kShading;
  Eigen::Vector3d direction = Eigen::Vector3d::Zero();  // ω', kNormals only
  Eigen::Vector3d color = Eigen::Vector3d::Ones();      // L_sun (kShading: 1)
};

// The one implementation of the relight formula (the method, the baselines, eval's GT-layer bound):
//   out = R ⊙ (w_ind ⊙ S_ind + w_sky ⊙ S_sky + w_sun ⊙ v' · S_sun')
// on covered pixels, the input radiance elsewhere (sky, unreconstructed). One parallel pass over
// the rows; a non-finite result (a corrupt layer value) becomes 0, never a NaN pixel.
struct RecombineInputs {
  const Image& input;             // 3 ch, kept where covered = 0
  const Mask& covered;
  const Image& reflectance;       // R, 3 ch
  const Image& sky_shading;       // S_sky, 3 ch
  const Image& indirect_shading;  // S_ind, 3 ch
  const Image& new_visibility;    // v', 1 ch
  NewSunShading sun;              // S_sun'
  RelightWeights weights;
};

struct RecombineCounts {
  size_t covered = 0;   // covered pixels
  size_t shadowed = 0;  // of them with v' < 0.5
};

// `out` is resized to the input's size (its buffer reused when it has it). Throws InternalError
// on a size mismatch.
RecombineCounts Recombine(const RecombineInputs& in, Image* out);

}  // namespace sunshift
