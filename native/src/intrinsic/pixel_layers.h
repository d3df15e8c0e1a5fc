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

// Session 8 (docs/multiview_vote.md, "Session 8: votes in the tri-map"): the other views'
// evidence (OtherViewsShadowEvidence: at each pixel with a photo-consistent voter, the voters'
// mean shadow fraction 1 − v̂) inside the matte. A known pixel whose voters are split
// (|v̂ − ½| <= margin) or confidently on the other side of ½ from its label becomes unknown;
// every unknown pixel with a confident v̂ gets the soft constraint soft_weight·λ·(v − v̂)²
// (Levin et al. 2008 §3: (L + Λ) v = Λ v̂). Pixels without a voter keep today's tri-map.
struct VoteTrimapOptions {
  bool enabled = true;  // session 9: on with the narrow lit vote (docs/multiview_vote.md "Session 9")
  double margin = 0.1;        // the votes' margin (MultiViewVoteOptions::margin)
  bool demote = true;         // known pixels the voters dispute become unknown
  double soft_weight = 0.01;  // soft λ as a fraction of the hard constraints' λ; 0: no soft term
  // Diagnostic (oracle (i) with GT evidence): the known pixels take the evidence's binary value,
  // the band stays ours and unconstrained; demote and soft_weight are ignored.
  bool known_from_evidence = false;
};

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
  VoteTrimapOptions vote_trimap;  // used only with an `other_views_shadow` image
};

struct PixelLayersResult {
  IntrinsicLayers layers;
  size_t band_pixels = 0;         // unknown pixels of the tri-map (the vote-demoted ones included)
  size_t vote_demoted = 0;        // known pixels the other views' evidence made unknown (vote_trimap)
  size_t vote_soft = 0;           // unknown pixels given a soft constraint toward the voters' v̂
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
// convention (R = 0, shadings 0, v = 1, label 0.5). other_views_shadow: optional, 1 ch, the other
// views' shadow fraction (−1 where no voter), used with options.vote_trimap.enabled; null or empty,
// or without a voter anywhere, the tri-map is today's exactly.
PixelLayersResult ComputePixelLayers(const View& view, const PixelLighting& lighting, const Image& binary_labels,
                                     const std::vector<ViewSample>& samples, const VertexIrradiance& irradiance,
                                     const Eigen::Vector3d& sun_color, const PixelLayersOptions& options = {},
                                     const Image* other_views_shadow = nullptr);

// Pixels within radius (Chebyshev) of a 4-neighbour pair of mask pixels whose binary values
// differ. values: 1 ch, compared as value < 0.5; mask: where pixels take part.
Mask BoundaryBand(const Image& values, const Mask& mask, int radius);

}  // namespace sunshift
