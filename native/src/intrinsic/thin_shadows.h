// Thin partial cast shadows on sun-facing surfaces (beyond the thesis; issue #5).
//
// The shadows of poles, posts and window reveals are 1–3 px wide at 320×240 and cover their pixels
// only in part (GT v 0.2–0.6), the proxy drops their casters (its ṽ says lit), and neither segment
// nor pixel labels see them: R_0 = I / S_env and R_1 = I / S_tot both miss the lit material. What
// does separate such a shadow from a darker albedo line of the same shape (the paving's mortar
// joints, window frames) is its colour. A pixel p whose sun visibility drops from 1 to v keeps
// S_env and loses (1 − v)·S_sun, so against a lit reference of the same material,
//   loss_c = 1 − I_p,c / I_ref,c = (1 − v) · s_c,      s_c = S_sun,c / (S_sun,c + S_env,c)
// (the sun's share of the light, per channel: higher in red than in blue under a blue sky), while
// an albedo change of neutral tint darkens every channel alike, loss_c = 1 − ρ. Per candidate:
//   reference   I_ref = mean of the two pixels at ± reference_offset_px across a line through p,
//               for the one of 4 line directions (0°, 45°, 90°, 135°) that makes p darkest; both
//               must be sun-facing and labelled light: a structure under 3 px wide has them outside
//   shadow fit  a = ℓ·s / s·s, v̂ = 1 − a, residual r_s = |ℓ − a·s|
//   albedo fit  b = mean ℓ, residual r_n = |ℓ − b·1|
// p becomes shadow with v = max(0, v̂) when v̂ + δ < max_visibility (eval's shadow is v < 0.5) and
// r_s < colour_fit_ratio · r_n (the sun/sky colour explains the darkening better than a neutral
// albedo change by that factor); its R is re-divided by the new S_tot (the lit material again).
// δ = max |cos_ref − cos_p| / cos_p over the two references (the proxy's sun cosines): a reference
// on a surface turned more to the sun (a box's top face above its side) darkens p by δ·s with
// no shadow at all, the same colour signature, so the fitted v must stay below the threshold
// even if δ of it were the cosine's.
// Decisions are made from the input layers only, then applied, so they do not depend on order.
//
// Measured before it was built (bench/thin_diag.py; docs/labelling.md "Session 6"): on the courtyard
// the fitted v of the relabelled GT-shadow pixels is within 0.05 of GT v (median), and the F1 gain
// holds at every proxy level for colour_fit_ratio 0.4–0.6.
#pragma once

#include <string>

#include "core/image.h"
#include "intrinsic/layers.h"

namespace sunshift {

struct ThinShadowOptions {
  int reference_offset_px = 2;     // lit references at ± this many px across the line (thin = < 3 px wide)
  double max_visibility = 0.5;     // relabel only if the fitted v is below eval's shadow threshold
  double colour_fit_ratio = 0.5;   // r_s < ratio · r_n: the shadow's colour fits twice as well as a grey change
  float min_reference = 1e-6f;     // guard of I_ref and S_tot per channel
};

struct ThinShadowResult {
  int candidates = 0;          // labelled-light sun-facing pixels with two lit references in some direction
  int found = 0;               // relabelled shadow (v = fitted v, label 0, R re-divided)
  double mean_visibility = 0;  // mean v written on the found pixels (0 when none)
  std::string message;         // one line
};

// rgb: the photo (3 ch); valid: 1 where the photo is usable (not clipped); lighting: the proxy's
// covered mask and sun cosine (sun-facing = covered ∧ cosine > 0); layers: stage 6/7 output,
// updated in place (visibility, shadow_label, reflectance). Non-finite photo values, pixels with
// S_sun = 0 and references darker than min_reference are skipped. Sizes must agree (InternalError);
// invalid options throw Error.
ThinShadowResult DetectThinShadows(const Image& rgb, const Mask& valid, const PixelLighting& lighting,
                                   IntrinsicLayers* layers, const ThinShadowOptions& options = {});

}  // namespace sunshift
