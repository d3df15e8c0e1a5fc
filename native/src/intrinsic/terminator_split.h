// Photo-placed split of labelled shadow at the proxy's terminator (beyond the thesis; issue #5).
//
// The proxy fattens posts, trunks and beams and blobs the canopies, so its terminator (n·ω = 0)
// lands a pixel or more off the photo's, and there the pixel cut has no evidence (R_0 ≈ R_1 at a
// small proxy cosine). Across such a structure the photo shows the lit level and the shadowed level
// of one material side by side; a pixel between them is lit when it is brighter than their midpoint:
// with I = I_s + v · (I_l − I_s) that is v ≥ ½, DESIGN.md's "lit" (v_sun ≥ 0.5). So a pixel p
// labelled shadow, facing away by the proxy or sun-facing within zone_px of a facing-away pixel,
// becomes light when
//     lum(I_p) ≥ ½ (I_s + I_l),   I_s = median lum of the labelled-shadow pixels,
//                                 I_l = median lum of the labelled-light sun-facing pixels,
// both over the pixels within reference_radius_px (Chebyshev) of p whose log-chromaticity is within
// chroma_tolerance (L1) of p's (the same-material test of stage 6's facing-away sun estimate), and
// I_l ≥ min_contrast · I_s (otherwise the references carry no lit/shadow contrast). Without both
// references the label stays. Every decision reads the input labels only (order-free).
#pragma once

#include <string>

#include "core/image.h"

namespace sunshift {

struct TerminatorSplitOptions {
  // Sun-facing pixels this close (Chebyshev) to a facing-away pixel are candidates, with the
  // facing-away ones: bench/f1_map.py's TERM and FA zones, where the proxy's terminator is unreliable.
  int zone_px = 9;
  int reference_radius_px = 3;     // as PixelRefineOptions::reference_radius_px
  double chroma_tolerance = 0.15;  // as PixelLayersOptions::facing_away_chroma
  double min_contrast = 1.05;      // I_l / I_s at or above this, or no decision
};

struct TerminatorSplitResult {
  Image pixel_labels;       // 1 ch: the input labels with the split applied
  int candidates = 0;       // labelled-shadow pixels in the zone
  int with_references = 0;  // ... that had both a shadow and a lit same-material reference
  int to_light = 0;         // ... relabelled light
  std::string message;      // one line
};

// rgb: the photo (3 ch, linear); mask: pixels that take part (proxy-covered, valid photo);
// labels: 1 ch, 0 shadow / 1 light / other unlabelled; sun_cosine: 1 ch, <= 0 where the proxy faces
// away from the sun (PixelLighting::sun_cosine). Non-finite photo pixels neither change nor serve as
// references. Sizes must agree (InternalError); invalid options throw Error.
TerminatorSplitResult SplitAtPhotoTerminator(const Image& rgb, const Mask& mask, const Image& labels,
                                             const Image& sun_cosine, const TerminatorSplitOptions& options = {});

}  // namespace sunshift
