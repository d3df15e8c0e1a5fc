// Stage 5 of one view (thesis §3.4.1, DESIGN.md stage 5): over-segment the photo, give each
// segment its candidate reflectances R(0), R(1) from the proxy vertices it sees, and label
// shadow / light by the exact min cut of the labelling energy (intrinsic/labelling.h).
#pragma once

#include <string>
#include <vector>

#include "intrinsic/labelling.h"
#include "intrinsic/layers.h"
#include "intrinsic/pixel_refine.h"
#include "intrinsic/segmentation.h"
#include "intrinsic/terminator_split.h"
#include "io/scene.h"
#include "lighting/gather.h"
#include "lighting/irradiance.h"

namespace sunshift {

struct ShadowLabelOptions {
  enum class Segmenter { kSlic, kMeanShift };
  Segmenter segmenter = Segmenter::kSlic;  // measured default: see docs/labelling.md and the issue notes
  SlicOptions slic;
  MeanShiftOptions mean_shift;
  SegmentStatsOptions stats;
  LabellingOptions labelling;
  // The proxy's ṽ as prior evidence beside the image's (LabelShadowsWithPrior); false runs the
  // thesis' labelling alone (LabelShadows).
  bool proxy_prior = true;
  ProxyPriorOptions prior;
  // Weight of a pixel whose proxy normal faces away from the sun in its segment's proxy-shadow
  // fraction (a cast-shadow pixel counts 1). Below 1 because the proxy's normals are approximate
  // (blob canopies, fattened posts): the photo may then overrule the geometry. Courtyard, same run:
  // 1.0 → F1 0.9295, 0.9 → 0.930, 0.8 → 0.932, 0.7 → 0.933, 0.6 → 0.921, 0.5 → 0.805 (every
  // attached region turns lit); 0.8 keeps a margin from that cliff.
  double facing_away_prior = 0.8;
  // Multi-view fusion (beyond the thesis): a segment's prior becomes
  // (1 − fusion_weight) · proxy fraction + fusion_weight · the other views' shadow votes of the
  // vertices that project into it (FuseLabelsAcrossViews), where it has any.
  double fusion_weight = 0.5;
  // "Model only what a scene needs": a view whose confident cast shadow covers less than this
  // fraction of its proxy pixels skips labelling and keeps the proxy's visibility.
  double min_shadow_fraction = 0.002;
  // Sample R(0), R(1) at every n-th proxy pixel (shadings interpolated from the vertices);
  // 0 samples at the projected vertices only, as the thesis does with its dense MVS point clouds.
  int pixel_sample_step = 2;
  // Re-decide every labelled pixel by a pixel-level min cut (intrinsic/pixel_refine.h).
  bool refine_pixels = true;
  PixelRefineOptions pixel_refine;
  // After the pixel cut: labelled shadow at the proxy's terminator turned light where the photo is
  // above the midpoint of its same-material shadow and lit levels (intrinsic/terminator_split.h).
  bool split_terminators = false;
  TerminatorSplitOptions terminator_split;
};

struct ViewShadowLabels {
  bool ran = false;
  std::string why;     // what was run, or why it was skipped
  Image pixel_labels;  // 1 ch: 0 shadow, 1 light, 0.5 unlabelled (empty if !ran)
  int segments = 0;
  int samples = 0;
  ShadowLabelling labelling;
  PixelRefineResult refinement;  // when options.refine_pixels
  TerminatorSplitResult terminator_split;  // when options.split_terminators
};

// What stage 5 computes from the photo and the proxy lighting alone, before any prior evidence: the
// skip decision, the segments, their statistics and candidate reflectances, and the pixel cut's
// S_env and S_sun. Computed once per view, it serves every labelling pass of a decompose (the
// second pass relabels with new evidence over the same segments; docs/solvers.md, session 8).
struct ViewSegments {
  bool ran = false;   // false: labelling skipped, `why` says why
  std::string why;
  Segmentation segmentation;
  std::vector<SegmentStats> stats;
  SegmentReflectances reflectances;
  int samples = 0;    // reflectance samples aggregated
  Image env_shading;  // 3 ch S_env = S_sky + S_ind (when options.refine_pixels)
  Image sun_shading;  // 3 ch L_sun · max(0, n·ω) (when options.refine_pixels)
  Mask mask;          // covered ∧ valid (when options.split_terminators)
};

// confident_shadow_pixels: the stage-4 confident shadow of this view (K-means ∩ ṽ).
ViewSegments SegmentViewForLabels(const View& view, const PixelLighting& lighting,
                                  const std::vector<ViewSample>& samples, const VertexIrradiance& irradiance,
                                  const Eigen::Vector3d& sun_color, size_t confident_shadow_pixels,
                                  const ShadowLabelOptions& options = {});

// The labels of a segmented view, with the optional prior evidence `fused_shadow` (per pixel, a
// shadow fraction in [0, 1], < 0 where there is none). `options` must be the ones `segments` was
// computed with.
ViewShadowLabels LabelSegmentedView(const ViewSegments& segments, const View& view, const PixelLighting& lighting,
                                    const ShadowLabelOptions& options = {}, const Image* fused_shadow = nullptr);

// SegmentViewForLabels then LabelSegmentedView.
ViewShadowLabels LabelViewShadows(const View& view, const PixelLighting& lighting,
                                  const std::vector<ViewSample>& samples, const VertexIrradiance& irradiance,
                                  const Eigen::Vector3d& sun_color, size_t confident_shadow_pixels,
                                  const ShadowLabelOptions& options = {}, const Image* fused_shadow = nullptr);

// Per view, at the pixels of its projected vertices: the fraction of the OTHER views that label
// the vertex shadow (among those that see it sun-facing and labelled it), -1 elsewhere and where
// no other view voted. Leave-one-out, so that a view's own labels do not vote for themselves.
std::vector<Image> FuseLabelsAcrossViews(const std::vector<std::vector<ViewSample>>& samples,
                                         const std::vector<Image>& pixel_labels,
                                         const std::vector<const PixelLighting*>& lighting, int vertex_count);

// Layers with the labels' visibility: light → 1 (0 where the surface faces away from the sun),
// shadow → 0, unlabelled → the proxy's ṽ; shadings from the proxy; R = I / S.
IntrinsicLayers LabelledLayers(const View& view, const PixelLighting& lighting, const Image& pixel_labels,
                               const Eigen::Vector3d& sun_color);

}  // namespace sunshift
