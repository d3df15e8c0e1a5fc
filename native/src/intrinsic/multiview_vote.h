// Multi-view shadow-label votes at pixel density (beyond the thesis; issue #5 item 5).
//
// The thesis labels each view alone. Here every labelled pixel p of view A takes its proxy point X
// (the hit triangle's vertices weighted by the pixel's barycentrics), and every other labelled view
// B that sees X votes with its stage-5 label at X's projection (bilinear over the four pixels
// around it). B sees X when X projects inside B, in front of it, B is on the side of X's triangle
// that A sees, and X's depth in B is within `depth_slack` of B's proxy depth interpolated at the
// projection (a z-buffer test: an occluded X lies behind what B sees there). The proxy is approximate: X is often not on the true surface (fattened posts, blob
// canopies, noisy vertices), and B then looks at another point. A vote therefore counts only where
// the two photos agree on X's radiance — a diffuse point has the same radiance in every view
// (photo-consistency, the test of multi-view stereo): max over channels of |ln I_A(p) − ln I_B(x_B)|
// ≤ `photo_tolerance`. A lit and a shadowed sample of one material differ by ln(1 + S_sun/S_env)
// (≈ 1.6 on the courtyard), far above the tolerance, so a consistent voter shares p's visibility.
// Where p has at least `min_voters` consistent voters, p's own label joins them as one more
// voter, and p takes their mean label where it is farther than `margin` from ½: a majority of
// the views that see the point decides, and two views that disagree both keep their labels.
// Votes come from the first-pass labels of every
// view, so the result does not depend on the order of the views.
//
// Measured before it was built (bench/mview_oracle.py, courtyard and proxy levels 0–3): without
// the photo test, even the other views' GT visibility voted this way LOWERS F1 (0.9318 → 0.9270):
// reprojected through the L2 proxy, a single GT voter contradicts A's GT on 6 % of the pixels near
// the proxy's terminator and 22 % of the facing-away ones of views 6–10, worse than our labels.
// With it, our own labels' votes raise F1 at every proxy level 0–3 (docs/multiview_vote.md).
#pragma once

#include <string>
#include <vector>

#include "core/image.h"
#include "geometry/camera.h"
#include "geometry/mesh.h"
#include "geometry/view_maps.h"
#include "intrinsic/layers.h"

namespace sunshift {

struct MultiViewVoteOptions {
  // Largest ln-radiance difference (max over RGB) between p and a voter's sample: above the
  // rendering / sensor noise and resampling error, far below a lit/shadow ratio's log (≈ 1.6).
  double photo_tolerance = 0.2;
  // p takes the vote when |mean label − ½| > margin, its own label counted: with itself and
  // two voters against it, 2/3 > 0.6 flips it; one voter against it and one for it, or one
  // against it alone, does not. The margin also discounts voters sampled across their own
  // boundary (a bilinear label near ½).
  double margin = 0.1;
  int min_voters = 1;             // consistent voters needed
  double depth_slack = 0.005;     // relative depth tolerance of the z-buffer test (0.5 %: 2.5 cm at 5 m)
  float log_epsilon = 1e-3f;      // ε of ln(I + ε), radiance units (the labelling's ε)
  // Final-v vote only: a moved pixel takes the voters' mean v (true), or v just across ½
  // (½ ∓ 0.01, false: the label flips, R = I / S_tot barely changes). Session 7 measured both.
  bool move_to_mean = true;
};

// One view's inputs. `labels` is stage 5's pixel image (0 shadow, 1 light, 0.5 unlabelled), or
// empty for a view that was not labelled (it neither votes nor is voted on).
struct MultiViewVoteView {
  const Camera* camera = nullptr;
  const Image* rgb = nullptr;     // linear radiance, 3 channels
  const Mask* valid = nullptr;    // photo pixels usable (not clipped, finite)
  const ViewMaps* maps = nullptr; // the proxy seen by the camera (depth, triangle id, barycentrics)
  const Image* labels = nullptr;
};

struct MultiViewVoteViewResult {
  Image labels;        // the view's labels after the vote (a copy of the input where nothing changed)
  int voted = 0;       // labelled pixels with a confident vote
  int to_shadow = 0;   // ... that the vote moved from light (or unlabelled) to shadow
  int to_light = 0;    // ... from shadow (or unlabelled) to light
  int consistent_voters = 0;  // (pixel, voter) pairs that passed visibility and photo-consistency
};

struct MultiViewVoteResult {
  std::vector<MultiViewVoteViewResult> views;  // one per input view, same order
  std::string message;                         // one line
};

// Throws Error when the per-view inputs disagree in size or the proxy has no triangles.
MultiViewVoteResult VoteLabelsAcrossViews(const Mesh& proxy, const std::vector<MultiViewVoteView>& views,
                                          const MultiViewVoteOptions& options = {});

// The same vote after all the passes (stages 6-7, lattice, thin shadows), with the views' FINAL v
// as `labels` (1 channel in [0, 1]): the same projection, side, z-buffer and photo-consistency
// tests; any finite v in [0, 1] votes. p's own v joins its consistent voters; where their mean is
// farther than `margin` from ½ on the other side of ½ from p's v, p's v becomes that mean. The
// result's `labels` are the voted v images; `to_shadow` / `to_light` count the pixels moved across ½.
MultiViewVoteResult VoteFinalVisibilityAcrossViews(const Mesh& proxy, const std::vector<MultiViewVoteView>& views,
                                                   const MultiViewVoteOptions& options = {});

// The other views' evidence for a second pass of stage 5 (session 7): per view, at each pixel with
// at least one photo-consistent voter (the same tests as the final-v vote, on `labels` = the views'
// final v), the voters' mean shadow fraction 1 − v; −1 elsewhere. Leave-one-out: a view's own v is
// not its evidence. Empty images for views with empty `labels`. In the form of the stage-5 prior's
// `fused_shadow` (LabelViewShadows).
std::vector<Image> OtherViewsShadowEvidence(const Mesh& proxy, const std::vector<MultiViewVoteView>& views,
                                            const MultiViewVoteOptions& options = {});

// Diagnostic (session 8, the tri-map oracles): evidence in OtherViewsShadowEvidence's form from a
// GT visibility, 1 − v_gt where `reach` has a voter (reach >= 0) or everywhere when !only_reach,
// −1 elsewhere. Empty when `reach` is empty (an unlabelled view).
Image OracleShadowEvidence(const Image& gt_visibility, const Image& reach, bool only_reach);

// Writes a voted v into the layers where it differs: v, the label (v < ½ shadow) and R = I / S_tot
// re-divided (guarded, clamped, as DivideReflectance). Returns the pixels changed.
int ApplyVotedVisibility(const Image& rgb, const Image& voted, IntrinsicLayers* layers);

}  // namespace sunshift
