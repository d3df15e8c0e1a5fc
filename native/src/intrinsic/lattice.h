// After stage 7, beyond the thesis: the lit gaps of a slat lattice's shadow. A pergola throws
// shadow stripes at a 4-6-px period on a 320x240 view; its lit gaps are 1-2 px wide and only partly
// lit (GT v 0.55-0.7 on the courtyard). The pixel cut labels the whole lattice shadow (no lit
// segment within its 3-px reference radius), and stage 7's labelled-shadow re-solve, which does see
// the gaps' sunlight, is capped below 0.5 so that a label stands. Where that re-solve's fitted
// visibility alternates across 0.5 as a lattice does, the cap is lifted for the pixels that ask for
// more. A wide penumbra, a pole's shadow or a corner changes label at most twice along a 9-px line
// and keeps the cap. The lift only raises v (it never calls anything shadow).
#pragma once

#include <string>

#include "core/image.h"
#include "intrinsic/layers.h"

namespace sunshift {

// Where a binary map alternates: at least `min_transitions` changes between neighbouring domain
// pixels along the row or the column segment of `half_length_px` px each side of the pixel.
// 3 changes within 9 px: more than one shadow structure, a period of at most 6 px.
struct AlternationOptions {
  int half_length_px = 4;
  int min_transitions = 3;
};

// binary: 1 ch, compared as < 0.5; domain: the pixels taking part. Pixels outside the domain are 0.
Mask AlternatingPixels(const Image& binary, const Mask& domain, const AlternationOptions& options = {});

struct LatticeLiftOptions {
  bool enabled = true;
  AlternationOptions alternation;
  // Only fits at or above this are lifted: a margin over the 0.5 of DESIGN.md's shadow test for the
  // fit's per-pixel noise. On the courtyard's proxy levels 0 / 1 / 2 / 3 (before the thin-shadow
  // pass), 0.55 against 0.5: shadow F1
  // 0.9513 / 0.9379 / 0.9325 / 0.8942 against 0.9513 / 0.9378 / 0.9323 / 0.8941 (docs/labelling.md,
  // "Session 6"); an upper bound (fits >= 0.9 kept capped) changed F1 by at most 0.0001.
  float min_fit = 0.55f;
};

struct LatticeLiftResult {
  size_t alternating_pixels = 0;  // sun-facing pixels whose fitted visibility alternates
  size_t lifted = 0;              // labelled-shadow pixels given their uncapped fit
  std::string message;
};

// shadow_fit: RefinementResult::shadow_fit (the uncapped fit of stage 7's labelled-shadow pixels,
// −1 elsewhere; empty when there is none). covered: the proxy pixels; the alternation is measured
// over those with S_sun > 0 (stage 7's domain). Raises v of the alternating pixels whose fit is at
// least min_fit to the fit and divides R again.
LatticeLiftResult LiftLatticeShadowCap(const Image& radiance, const Mask& covered, const Image& shadow_fit,
                                       const LatticeLiftOptions& options, IntrinsicLayers* layers);

}  // namespace sunshift
