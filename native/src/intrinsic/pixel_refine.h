// Pixel-level re-decision of the stage-5 shadow labels (beyond the thesis; issue #5).
//
// Segments cannot follow a 1-px attached outline or a 2–3-px pole shadow, and their boundaries
// are off by a pixel where the photo's edge is soft. Every labelled pixel p is re-decided by an
// exact s-t min cut over the pixel grid, with
//   unary   cost_x(p) = evidence_weight · min(h_x(p), cap) / cap  + segment_weight · [x ≠ segment label]
//           h_x(p)    = min over the segments t seen within reference_radius_px of p of
//                       D(R_x(p), R̂_t)   (D of eq. 3.6, R_0 = I / S_env, R_1 = I / (S_sun + S_env))
//           R̂_t       = per-channel median of R_{y_t} over the pixels of segment t (y_t its label): robust
//                       to a thin shadow inside it, so a 2-px shadow in a lit segment has R_0 ≈ R̂_t.
//   pairwise, 4-neighbours: smoothness · exp(−|ln I_p − ln I_q|² / (2σ²)) · [x_p ≠ x_q] (contrast-
//           sensitive Potts: cheap to cut along the photo's edges, where shadow boundaries are).
// Pixels facing away from the sun (S_sun = 0) have R_0 = R_1: no evidence, the segment label and
// their neighbours decide.
#pragma once

#include <string>

#include "core/image.h"
#include "intrinsic/segmentation.h"

namespace sunshift {

struct PixelRefineOptions {
  int reference_radius_px = 3;   // segments whose pixels are this close (Chebyshev) supply R̂
  double evidence_weight = 1.0;  // scale of the reflectance-evidence unary
  double evidence_cap = 1.5;     // D (log-RGB L1) at which evidence saturates (ProxyPriorOptions::reference_cap)
  double segment_weight = 0.1;   // cost of leaving the segment's label
  double smoothness = 0.5;       // Potts weight between equal-colour 4-neighbours
  double contrast_sigma = 0.3;   // σ of the colour term, in ln-radiance (L2 over RGB)
  float log_epsilon = 1e-3f;     // ε of D and of ln I
};

struct PixelRefineResult {
  Image pixel_labels;      // 1 ch: 0 shadow, 1 light, 0.5 where the input was unlabelled / excluded
  int to_shadow = 0;       // pixels the cut moved from light to shadow
  int to_light = 0;        // ... from shadow to light
  int nodes = 0;           // pixels re-decided
  double energy = 0;       // exact minimum of the pixel energy
  std::string message;     // one line
};

// rgb: the photo (3 ch); segmentation: the stage-5 segments (-1 excluded); segment_labels: 1 ch
// pixel labels of the segments (0, 1, 0.5 unlabelled); env_shading, sun_shading: 3 ch S_env and
// S_sun = L_sun · max(0, n·ω). Pixels that are excluded, unlabelled, non-finite or have
// S_env <= 1e-6 in a channel keep their input label. Sizes must agree (InternalError); invalid
// options throw Error.
PixelRefineResult RefinePixelLabels(const Image& rgb, const Segmentation& segmentation, const Image& segment_labels,
                                    const Image& env_shading, const Image& sun_shading,
                                    const PixelRefineOptions& options = {});

}  // namespace sunshift
