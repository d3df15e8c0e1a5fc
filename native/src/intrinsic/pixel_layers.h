// Stage 6 of one view (thesis §3.4.2, DESIGN.md stage 6): per-pixel layers from the binary
// shadow labels. Penumbra visibility by Levin matting from the tri-map of the binary visibility
// (the labels where labelling ran, the proxy's ṽ elsewhere); S_sun, S_sky, S_ind propagated from
// the projected vertices to the pixels by image-guided propagation with a band along the shadow
// boundaries excluded, the band then filled by diffusion; R = I / S_tot with the clamp.
#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

#include "intrinsic/layers.h"
#include "intrinsic/matting.h"
#include "intrinsic/propagation.h"
#include "io/scene.h"
#include "lighting/gather.h"
#include "lighting/irradiance.h"

namespace sunshift {

struct PixelLayersOptions {
  // Unknown band of the tri-map: the pixels on either side of a binary shadow boundary, dilated
  // by this many pixels (Chebyshev). 0 (a 2-px band) scored best on the courtyard: wider bands
  // let the matte shrink the shadows (docs/solvers.md "Stage 6 on the courtyard").
  int matte_band_px = 0;
  // x2 coarse solve + guided upsampling, tolerance 1e-8: on the courtyard as accurate as the full
  // solve for 1/6 of its time, x4 a little less accurate (docs/solvers.md "Stage 6").
  MattingOptions matting = [] { MattingOptions m; m.coarse_factor = 2; return m; }();
  // A pixel labelled light keeps v = 1 where the proxy's normal faces away from the sun: the
  // proxy's normals are approximate (fattened posts, blob canopies), the label is the photo's
  // evidence. S_sun stays the proxy's (0 there), so R there is unchanged.
  bool trust_labels_when_facing_away = true;
  // ... and such a pixel then gets the sun cosine its photo implies: c = median over the nearby
  // (Chebyshev radius) lit sun-facing pixels q of similar chromaticity (L1 of log-chromaticity
  // below facing_away_chroma) of median_c (I_p / R_q − S_env,p) / L_sun, clamped to [0, 1]: the
  // same-material assumption of stage 5. Without such a q, S_sun stays 0. The relighter carries
  // the estimate as an effective normal (MeasuredSunNormals, the delta cosine). On the courtyard,
  // same run: reflectance LMSE 0.0138 → 0.0120, shading LMSE 0.0081 → 0.0072, relit PSNR
  // +0.46 / +0.13 / +0.14 / +0.51 dB (az+10 / az+40 / el+15 / el−15); without the delta cosine
  // the same estimate lost 0.06–0.27 dB.
  bool estimate_facing_away_sun = true;
  int facing_away_radius_px = 5;
  double facing_away_chroma = 0.15;
  // Shadings: true propagates the vertex values with the photo as guide (thesis §3.4.2); false
  // keeps the barycentric splat of the vertex values (the proxy-only shadings).
  bool propagate_shadings = false;
  int shading_band_px = 3;  // band along shadow boundaries excluded from the propagation, then diffused
  MattingOptions propagation = PropagationOptions();
  ScreenedPoissonOptions diffusion;
};

struct PixelLayersResult {
  IntrinsicLayers layers;
  size_t band_pixels = 0;         // unknown pixels of the tri-map
  size_t constrained_pixels = 0;  // pixels that carried a vertex value into the propagation
  size_t facing_away_lit = 0;     // labelled-light pixels whose proxy normal faces away from the sun
  size_t facing_away_sun = 0;     // ... of which got a sun cosine from their lit neighbours
  MatteResult matte;              // visibility solve (empty alpha when there was no boundary)
  MatteResult shading;            // shading propagation (when propagate_shadings)
  DiffusionFillResult fill;       // band fill of the propagated shadings
  std::string message;            // one line: what ran, residuals, fallbacks
};

// binary_labels: 1 ch, 0 shadow / 1 light / 0.5 unlabelled (the stage-5 pixel labels), or empty
// for none (the proxy's ṽ everywhere). samples: the view's projected vertices (stage 1).
// Attached shadow (n·ω <= 0) stays v = 0; pixels the proxy does not cover get the proxy-only
// convention (R = 0, shadings 0, v = 1, label 0.5).
PixelLayersResult ComputePixelLayers(const View& view, const PixelLighting& lighting, const Image& binary_labels,
                                     const std::vector<ViewSample>& samples, const VertexIrradiance& irradiance,
                                     const Eigen::Vector3d& sun_color, const PixelLayersOptions& options = {});

// Pixels within radius (Chebyshev) of a 4-neighbour pair of mask pixels whose binary values
// differ. values: 1 ch, compared as value < 0.5; mask: where pixels take part.
Mask BoundaryBand(const Image& values, const Mask& mask, int radius);

}  // namespace sunshift
