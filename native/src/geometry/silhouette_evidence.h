// Camera-ray (silhouette) free-space evidence (session 9; docs/labelling.md "Session 9: camera-ray
// (silhouette) evidence"): pixels that see THROUGH a blob of the proxy to the surface behind it.
//
// A multi-view-stereo proxy is too big in places: a tree crown replaced by one sphere, posts and
// trunks fattened by inflation and a voxel remesh. A pixel p of view i whose camera ray first enters
// the proxy at e (a front face), leaves it at x (a back face) and meets the next surface at b (the
// next front face) may really see b: the material between e and b is not there. Under one lighting
// condition a Lambertian point has the same radiance in every view, its shadow included, so p sees
// through when
//   - its radiance matches b's as the other views that see b (by the proxy's z-buffer) photograph
//     it: d_b = median over those views of D(I_p, I_j(b)) <= match_tolerance, with at least
//     min_b_views of them, and
//   - it does not match e's: d_e = median over the other views that see e of D(I_p, I_j(e)) >=
//     mismatch_min, with at least min_e_views of them (e unseen by others: no evidence);
// D(a, c) = max over RGB of |ln(a + eps) - ln(c + eps)| (the multi-view vote's photo test,
// intrinsic/multiview_vote.h: brightness-normalised, a lit/shadow pair of one material differs by ~1.6).
// Where both hold, the segment camera -> just before b (end_margin) is empty: one FreeSegment
// (geometry/free_space.h) with weight
//   w = clamp((d_e - d_b) / weight_scale, 0, 1) * min(1, n_b / 3)
// (how much better b explains the pixel than e, and how many views attest b). A uniform-colour scene
// gives d_e ~ d_b ~ 0: nothing is emitted.
//
// A ray that leaves the blob and meets nothing has the sky as b: the sky is at infinity, so the
// views that see the sky in the ray's direction are its witnesses (options.sky_behind, on).
// Not evidence (counted in the report, never emitted): a ray that misses the proxy, whose first hit
// is a back face (a hole in front), that meets a second front face before any back face (a hole at
// the blob's back: its thickness is unknown, or the open ground sheet), a blob thinner than
// min_thickness_m, invalid or non-finite pixels; views whose photo is not loaded or not of the
// camera's size are an Error.
#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>

#include "geometry/free_space.h"
#include "geometry/raytracer.h"
#include "io/scene.h"

namespace sunshift {

struct SilhouetteEvidenceOptions {
  // Defaults chosen on the courtyard at proxy levels 1-3 against the level-0 truth (docs/labelling.md
  // "Session 9"): 0.15 / 0.40 / 1 e-view kept 93 % (L2) and 76 % (L3) precision; these keep 98 % and
  // 87 %, with 0.4 % and 0.8 % of the segments crossing true material inside the proxy.
  double match_tolerance = 0.10;  // d_b at most this (ln units: ~10 % per channel)
  double mismatch_min = 0.80;     // d_e at least this (a factor 2.2 in some channel)
  double weight_scale = 1.50;     // d_e - d_b at which the colour factor of the weight reaches 1
  int min_b_views = 2;            // other views that see b (z-buffer) and sample it
  int min_e_views = 2;            // other views that see e
  double min_thickness_m = 0.05;  // t_b - t_e along the ray
  // The segment stops this short of b: max(end_margin_m, end_margin_rel * t_b).
  double end_margin_m = 0.05;
  double end_margin_rel = 0.01;
  double depth_slack = 0.01;      // relative z-buffer tolerance of "view j sees X" (stage 1's 1 %)
  double min_view_cosine = 0.1;   // view j sees X's triangle at n . to_camera >= this (stage 1's)
  double log_epsilon = 1e-3;      // eps of D's logarithms (radiance units; the labelling's)
  int max_hits = 32;              // surfaces traced per ray before giving up on finding b
  int pixel_step = 1;             // every pixel_step-th pixel in x and y
  // A blob with nothing behind it (the ray leaves it and meets nothing: a crown against the sky): b
  // is the sky in the ray's direction, which every view photographs with the same radiance where it
  // too sees sky there (its proxy misses the four pixels around the direction's projection); the
  // same tests, with at least sky_min_views such witnesses and sky_min_e_views views of e, and the
  // segment ends sky_past_exit_m past the blob's exit x. Measured (docs/labelling.md "Session 9"):
  // precision 1.00 / 1.00 / 0.99 at levels 1 / 2 / 3 with one witness and one view of e; few rays
  // have two witnesses (the cameras look down). false: such rays give no evidence.
  bool sky_behind = true;
  int sky_min_views = 1;
  int sky_min_e_views = 1;
  double sky_past_exit_m = 0.5;
  bool keep_candidates = false;   // fill SilhouetteReport::candidates (the bench's truth check)
};

// One pixel whose ray has the structure e (front) -> x (back) -> b (front): what the test saw.
struct SilhouetteCandidate {
  int view = -1, x = -1, y = -1;
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();     // camera centre
  Eigen::Vector3d direction = Eigen::Vector3d::Zero();  // unit world ray
  double t_entry = 0, t_exit = 0, t_behind = 0;         // e, x, b along the ray (metres; b +inf: sky)
  double t_end = 0;                                     // the segment's end, were it emitted
  bool sky = false;                                     // nothing behind the blob (options.sky_behind)
  float d_b = -1, d_e = -1;                             // medians (-1: no view)
  // Spread of the other views' samples among themselves: the median of D over their pairs (-1 with
  // fewer than two): small at a true surface point, large at a point of empty space.
  float spread_b = -1, spread_e = -1;
  int n_b = 0, n_e = 0;                                 // views that sampled b, e
  float weight = 0;                                     // 0 where not emitted
  bool emitted = false;
};

struct SilhouetteReport {
  size_t pixels = 0;             // pixels examined (valid, finite)
  size_t invalid_pixels = 0;     // skipped: masked or non-finite radiance
  size_t misses = 0;             // ray misses the proxy
  size_t back_first = 0;         // first hit is a back face
  size_t open_blob = 0;          // a second front face before any back face
  size_t sky_behind = 0;         // leaves the blob and meets nothing
  size_t too_thin = 0;           // t_b - t_e < min_thickness_m
  size_t candidates = 0;         // e -> x -> b rays tested
  size_t few_views = 0;          // ... with fewer than min_b_views / min_e_views views
  size_t ambiguous = 0;          // ... where b matches but e does not mismatch (uniform colour)
  size_t emitted = 0;            // segments
  size_t sky_candidates = 0, sky_emitted = 0;  // ... of them with sky behind (options.sky_behind)
  double weight_sum = 0;
  std::vector<size_t> emitted_per_view;
  double seconds = 0;
  std::vector<SilhouetteCandidate> candidate_list;  // when options.keep_candidates
  std::string Summary() const;   // one line
};

// Throws Error (naming the view) for no views, a photo that is not loaded or not of its camera's
// size, or options out of range. The proxy is the RayTracer of the mesh the segments refer to.
FreeSegments SilhouetteFreeSegments(const std::vector<View>& views, const RayTracer& proxy,
                                    const SilhouetteEvidenceOptions& options = {},
                                    SilhouetteReport* report = nullptr);

// D(a, c) above: max over RGB of |ln(max(a, 0) + eps) - ln(max(c, 0) + eps)|; +inf for non-finite input.
double SilhouetteColourDistance(const Eigen::Vector3d& a, const Eigen::Vector3d& c, double eps);

// Writes segments as a binary little-endian PLY: 2N vertices (float x y z; 2k = from, 2k+1 = to of
// segment k) and N edges (int vertex1 vertex2, float weight, int view). Throws Error naming the path.
void WriteFreeSegmentsPly(const std::string& path, const FreeSegments& segments);
// Reads what WriteFreeSegmentsPly wrote (that exact layout); throws Error naming the file otherwise.
FreeSegments ReadFreeSegmentsPly(const std::string& path);

}  // namespace sunshift
