// Stage 7 of one view (thesis §3.5, DESIGN.md stage 7): same-reflectance lit/shadow pixel pairs
// across the shadow boundaries, the offset x_sl that equalises each pair's reflectance (eq. 3.19
// as corrected in DESIGN.md), S_env^n by the screened least squares of §3.5.2 (RefineEnvShading,
// w = 0.01, negative values re-constrained), and the penumbra v_sun re-solved from the closest pair
// and blended with the stage-6 matte; labelled-shadow pixels near the pairs whose light beyond S_env
// has the sun's colour get a v below 0.5 from the pair too (unblended).
#pragma once

#include <string>

#include "intrinsic/layers.h"
#include "intrinsic/propagation.h"

namespace sunshift {

struct RefinementOptions {
  int walk_px = 8;               // walk at most this far from a boundary pixel to each side
  float lit_threshold = 0.95f;   // a walk ends on the lit side at v >= this ...
  float shadow_threshold = 0.05f;  // ... and on the shadow side at v <= this
  int boundary_step = 2;         // use every n-th boundary pixel (in raster order) as a pair seed
  // Same reflectance: D (Σ_c |ln R_l − ln R_s|, eq. 3.6) of the pair's stage-6 reflectances below this.
  float max_reflectance_distance = 0.6f;
  // Chromatic alignment (Guo et al. 2011): the lit/shadow ratio I_l / I_s of every channel within
  // this factor of the one predicted by the layers, (S_sun + S_env) / S_env at the pair.
  float max_ratio_error = 2.0f;
  float min_intensity_gap = 0.02f;  // |I_l − I_s| / I_l per channel below this: pair rejected (eq. 3.19)
  EnvRefinementOptions env;         // w = 0.01 (thesis §3.5.2)
  bool resolve_penumbra = true;     // re-solve v in 0 < v < 1 from the closest pair
  // Beyond §3.5, with resolve_penumbra: labelled-shadow pixels (v = 0) within this many 4-neighbour
  // steps of a pair pixel get v from the closest pair too, where the light they show beyond S_env
  // has the sun's colour; 0 turns it off. Chosen from bench/degradation.py levels 0-3 (docs/solvers.md).
  int shadow_resolve_px = 10;
  float shadow_resolve_chroma = 0.3f;  // every channel's v within this fraction of the fitted v
  float shadow_resolve_max_visibility = 0.49f;  // below DESIGN.md's v < 0.5: the pixel stays labelled shadow
  // The re-solved v is blended with the stage-6 matte's: v = a·v_pair + (1 − a)·v_matte with
  // a = (S_sun / (S_sun + S_env))^this at the pixel (0: the re-solve alone, as before session 5).
  // The re-solve reads every darkening near a caster as lost sun; on the courtyard's band it runs
  // 0.10 low against GT v (S_env dips next to casters, the layers' S_env is diffused across the
  // band), the matte is unbiased (+0.01) but as noisy. Where S_sun dominates S_env the re-solve's
  // error is smallest. 2 measured best of 0 / 1 / 2 on the courtyard (docs/solvers.md, stage 7).
  float penumbra_sun_share_power = 2.0f;
};

struct RefinementResult {
  int pairs = 0;             // pairs kept
  int rejected = 0;          // walks that found both sides but failed a test
  size_t penumbra_pixels = 0;  // v re-solved
  size_t shadow_pixels_resolved = 0;  // labelled-shadow pixels given 0 < v < 0.5
  // Per pixel the v those pixels' pair fit asked for before the cap (1 ch; −1 elsewhere), read by
  // the lattice pass (intrinsic/lattice.h). Empty when nothing was resolved.
  Image shadow_fit;
  EnvRefinementResult env;
  std::string message;
};

// Refines `layers` (stage 6 output) in place: sky and indirect shading are scaled by S_env^n / S_env
// (their sum is what the pairs constrain), penumbra visibility re-solved, R = I / S_tot again.
// covered: the proxy pixels. A view without pairs is left unchanged (message says so).
RefinementResult RefineLayers(const Image& radiance, const Mask& covered, IntrinsicLayers* layers,
                              const RefinementOptions& options = {});

}  // namespace sunshift
