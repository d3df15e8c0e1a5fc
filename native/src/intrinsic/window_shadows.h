// Window-reveal shadows inside closed recesses (beyond the thesis; issue #5, session 7).
//
// A window is a recess 20–30 cm deep: a dark back face inside reveals. A multi-view-stereo proxy
// closes it (a voxel remesh fills anything under ~voxel size), so it has no caster for the shadow
// the reveal casts on the back face, its ṽ says lit, and the labels follow: the back face is dark by
// albedo anyway, so R_0 and R_1 both look like "a dark material". The thin-shadow test
// (intrinsic/thin_shadows.h) cannot take these pixels: its references 2 px away fall on the wall,
// another material, and inside the recess the shadow is not bluer than lit (the recess hides most
// of the sky: on a courtyard back face the measured loss is (0.80, 0.78, 0.80), neutral).
// What the photo does give is the back face's own lit level, next to the shadow. So, per window:
//   window      a 4-connected region of sun-facing pixels whose R is below darkness_ratio of the
//               mean R of the sun-facing pixels within surround_radius_px (a dark material in a
//               brighter surface), compact (≥ min_fill of its bounding box), between min_pixels
//               and max_pixels, inside a ring (Chebyshev distance 2–3 px) that is ≥ 80 % sun-facing
//               and whose median R is ≥ 1 / darkness_ratio times the region's
//   lit level   L_c = per-channel median photo over the region's labelled-lit pixels (v ≥ 0.5) at
//               or above their median luminance (the brighter half: a shadow strip up to half the
//               region leaves it lit); needs ≥ min_lit_fraction of the region labelled lit
//   sun share   s_c = median of S_sun,c / (S_sun,c + S_env,c) over those pixels (the layers' own)
//   per pixel   ℓ_c = 1 − I_c / L_c, a = ℓ·s / s·s, v̂ = clamp(1 − a, 0, 1) (eq. 3.1 at one albedo:
//               I = R (v S_sun + S_env), so I / L = 1 − (1 − v) s)
// A pixel of the region whose v is on the other side of 0.5 (eval's shadow threshold) than v̂ takes
// v = v̂ and the matching label; its R is re-divided by the new S_tot.
// The rim rule (inherit_ring_shadow, on; docs/labelling.md "Session 8"): a recess lies
// behind the wall plane and its sun rays leave through the opening, which the wall's rim surrounds.
// A cast shadow that covers the rim on every side covers the opening too, so where ≥ min_ring_shadow
// of the ring's sun-facing pixels (at least min_pixels of them) have v < 0.5, the region's pixels
// with v ≥ 0.5 take the median v of those shadowed ring pixels; the lit-level test is then skipped.
// Facing-away ring pixels carry no cast-shadow evidence (their v is 0 by convention) and are not
// counted; the ring need not be min_ring_sun_facing sun-facing for this rule. A uniform dark paint
// rectangle has v̂ ≈ 1 everywhere, so a lit one is left alone. Decisions are made from the input
// layers only, then applied.
//
// Measured before it was built (bench/window_diag.py; docs/labelling.md "Session 7: window-reveal
// shadows"): GT v on the windows' back faces would give +0.0017 F1 on the courtyard; this rule,
// emulated on decompose's output, +0.0014 there and +0.0012 / +0.0019 / +0.0014 at proxy levels
// 0 / 1 / 3, for darkness ratios 0.25–0.5 and ring ratios 2–5 alike.
#pragma once

#include <string>

#include "core/image.h"
#include "intrinsic/layers.h"

namespace sunshift {

struct WindowShadowOptions {
  bool enabled = true;
  double darkness_ratio = 1.0 / 3.0;  // a window's R at most this fraction of its surroundings'
  int surround_radius_px = 15;        // half-size of the box whose sun-facing mean R is "the surroundings"
  int min_pixels = 6;                 // smaller dark regions carry no lit level
  int max_pixels = 3000;              // larger ones are not a window (a dark facade, a shadowed wall)
  double min_fill = 0.5;              // region px / bounding-box px: a recess is a rectangle in the photo
  double min_ring_sun_facing = 0.8;   // of the ring's px: the window sits in a sun-facing wall
  double min_lit_fraction = 0.5;      // of the region's px labelled lit: else there is no lit level
  double min_sun_share = 0.05;        // below it (per channel) a shadow does not change the photo
  bool inherit_ring_shadow = true;    // the rim rule above (off: session 7's rule exactly)
  double min_ring_shadow = 0.8;       // of the ring's sun-facing px with v < 0.5: the rim is in shadow
  float min_reference = 1e-6f;        // guard of L_c and S_tot per channel
};

struct WindowShadowResult {
  int windows = 0;    // dark compact regions in sun-facing surroundings
  int used = 0;       // of those, with a lit level and a sun share
  int to_shadow = 0;  // labelled-lit px given v̂ < 0.5
  int to_light = 0;   // labelled-shadow px given v̂ ≥ 0.5
  int inherited = 0;  // windows whose rim is in cast shadow, given its v by the rim rule
  std::string message;
};

// rgb: the photo (3 ch); valid: 1 where it is usable (not clipped); lighting: the proxy's covered
// mask and sun cosine (sun-facing = covered ∧ cosine > kGrazingSunCosine); layers: stage 6/7 output,
// updated in place (visibility, shadow_label, reflectance). Non-finite pixels are skipped. Sizes
// must agree (InternalError); invalid options throw Error.
WindowShadowResult DetectWindowShadows(const Image& rgb, const Mask& valid, const PixelLighting& lighting,
                                       IntrinsicLayers* layers, const WindowShadowOptions& options = {});

}  // namespace sunshift
