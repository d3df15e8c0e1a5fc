// Stage 8 (the shadow caster, thesis §4.1.2) and the new-sun visibility v' of stage 9 (§4.1.3).
//
// Per view, the shadow pixels are lifted towards the sun by their distance to the proxy along the
// sun ray, triangulated in image space into a 2.5-D "caster" sheet that, by construction, casts
// exactly the photographed shadow at the original sun; moving the sun moves that shadow.
// Triangulation: 2 triangles per 2x2 block of grid vertices, the vertices being the lifted shadow
// pixels plus a ring of their lit neighbours placed half a pixel out, so that the sheet covers
// whole shadow pixels (centre-only vertices leave the boundary pixels' rays on the sheet's edge,
// where Embree hits or misses them at random: half a pixel of shadow lost all round).
//
// Receiver points: each pixel's point is the proxy point its camera ray hits (the view's position
// map, PixelLighting::position_world), not the thesis' "depth of the closest projected vertex".
// The thesis had only the MVS points; we have the dense ray-cast map, which is the same surface
// sampled exactly at the pixel centre, where the closest-vertex depth is piecewise constant over
// the vertex spacing and turns a smooth receiver into steps that show up as jagged moved shadows.
#pragma once

#include <Eigen/Core>
#include <memory>
#include <vector>

#include "core/image.h"
#include "geometry/camera.h"
#include "geometry/mesh.h"
#include "geometry/raytracer.h"
#include "intrinsic/layers.h"

namespace sunshift {

// What a shadow cluster without proxy support (< min_cluster_proxy_hits of its rays hit the proxy)
// becomes. The thesis drops it (its pixels go to light): a dark patch nothing explains is more
// likely a mislabelled dark material. But a caster that multi-view stereo dropped entirely (a pole,
// a thin rail) leaves exactly such a cluster, and dropping it erases a real shadow.
enum class UnsupportedClusters {
  kToLight,   // thesis §4.1.2: removed, pixels to light
  kStanding,  // kept; caster distance from a standing-occluder prior (see CasterOptions)
};

struct CasterOptions {
  double shadow_visibility = 0.8;   // τ_s: shadow where v_sun < τ_s (or labelled shadow), thesis §4.1.2
  int max_lit_hits = 3;             // ε: a caster triangle crossed by more lit-pixel sun rays goes
                                    // (every crossing along a ray counts, not only the first)
  int min_cluster_pixels = 100;     // smaller 8-connected shadow clusters go to light
  double min_cluster_proxy_hits = 0.3;  // fraction of a cluster's sun rays that must hit the proxy
  // kStanding: the occluder is taken to be a vertical prism (along `up`) of one height standing on
  // the receiver: exact for a pole, a wall or a box on flat ground. Its shadow length H·cot(el) is
  // this percentile of the cluster's run lengths along the sun (the lateral ends of a prism's shadow
  // have runs of exactly that length; a low percentile, not the minimum, resists clipped runs).
  double standing_run_percentile = 0.1;
  UnsupportedClusters unsupported_clusters = UnsupportedClusters::kStanding;
  // Receiver depth discontinuity: no caster triangle joins pixels whose camera depths differ by more
  // than this fraction (a shadow on a wall next to the ground far behind it).
  double max_depth_jump = 0.05;
  // Caster discontinuity: nor pixels whose caster distances differ by more than this fraction of
  // the larger (and more than caster_distance_jump_floor_px receiver pixels, so that the short
  // distances at a caster's foot do not split it). Not in the thesis; measured on the courtyard
  // (issue 6, per-view casters, same run): relit PSNR az+10/az+40/el+15/el−15 +0.37/+0.70/+0.03/
  // +0.15 dB over the sheet without it.
  double max_caster_distance_jump = 0.1;
  double caster_distance_jump_floor_px = 4.0;
  double ray_offset = 1e-4;         // ray origins move off the surface by this × proxy bbox diagonal
};

struct CasterCounts {
  size_t covered_pixels = 0;
  size_t attached_pixels = 0;       // n · ω <= 0: attached, not cast, shadow; never in the caster
  size_t shadow_pixels = 0;         // label shadow ∨ v < τ_s, covered, not attached
  size_t proxy_hits = 0;            // shadow pixels whose sun ray hits the proxy
  size_t filled_nearest = 0;        // no hit: distance of the nearest (8-connected, in-cluster) hit
  size_t filled_standing = 0;       // distance from the standing-occluder prior
  size_t clusters = 0;
  size_t clusters_removed_small = 0;
  size_t clusters_removed_unsupported = 0;  // kToLight only
  size_t clusters_standing = 0;             // kStanding only
  size_t pixels_moved_to_light = 0;
  size_t lit_rays = 0;              // lit pixels' sun rays traced against the caster
  size_t blocks_split_caster_jump = 0;  // 2x2 blocks left out at a caster-distance discontinuity
  size_t triangles_built = 0;
  size_t triangles_removed_lit = 0; // crossed by more than max_lit_hits lit rays
};

struct CasterInput {
  const Camera& camera;
  const PixelLighting& lighting;   // covered, position_world, normal_world of the view
  const Image& visibility;         // v_sun in [0, 1] (IntrinsicLayers::visibility)
  const Image& shadow_label;       // 0 shadow, 1 light, 0.5 unlabelled (IntrinsicLayers::shadow_label)
  const RayTracer& proxy;
  Eigen::Vector3d sun_direction;   // unit, towards the sun, above the horizon
  Eigen::Vector3d up = Eigen::Vector3d::UnitZ();
};

struct ViewCaster {
  Mesh mesh;              // the caster, world coordinates; 0 triangles for a shadow-free view
  Mask shadow_mask;       // final cast-shadow mask (after cluster removal)
  Mask moved_to_light;    // pixels of removed clusters: the layers should treat them as lit
  Image caster_distance;  // metres along ω_sun from the ray origin to the caster; 0 off the mask
  std::vector<int32_t> triangle_pixel;  // per mesh triangle: its 2x2 block's top-left pixel, y·w + x
  std::vector<int32_t> proxy_triangle;  // per pixel (y·w + x): the proxy triangle its sun ray hit, for
                                        // pixels of the final shadow mask; -1 elsewhere or without a hit
  CasterCounts counts;
};

// Throws Error for mismatched image sizes, a non-finite or zero sun, or a sun at or below the horizon.
ViewCaster BuildViewCaster(const CasterInput& input, const CasterOptions& options = {});

// Per proxy triangle, how many sun rays of the view's lit pixels (covered, outside `shadow_mask`,
// facing ω) cross it, every crossing along a ray counted: more than ε and the photograph
// contradicts the shadow that triangle casts (the thesis' lit-ray test of §4.1.2, on the proxy).
std::vector<int> ProxyLitCrossings(const PixelLighting& lighting, const Mask& shadow_mask, const RayTracer& proxy,
                                   const Eigen::Vector3d& sun_direction, double ray_offset = 1e-4);

// The shadow source per caster triangle (issue 6). Where the proxy's own shadow at the photographed
// sun agrees with the photographed shadow — every shadow pixel of the triangle's 2x2 block has its
// sun ray on a proxy triangle the view's lit rays do not contradict (≤ max_lit_hits crossings) —
// the proxy is a full 3-D caster there, and its shadow moves correctly for any sun, where the
// sheet (one depth per pixel) extrapolates; the sheet triangle goes and the proxy casts that
// shadow. Where they disagree (the proxy missed the caster, or the photo refutes it), the sheet
// stays. Returns the caster reduced to those triangles (mesh, triangle_pixel; masks unchanged).
// Courtyard, with the caster-distance rule, same run: relit PSNR az+10/az+40/el+15/el−15
// +0.01/+0.13/+0.01/−0.01 dB over the whole sheet (the shadow sheets the proxy replaces are few
// there: most of its shadows come from casters the proxy lacks or gets wrong).
struct SheetSelectionCounts {
  size_t triangles_in = 0;
  size_t triangles_on_proxy = 0;  // replaced by the proxy
};
ViewCaster CasterWhereProxyDisagrees(const ViewCaster& caster, const std::vector<int>& proxy_lit_crossings,
                                     int max_lit_hits = 3, SheetSelectionCounts* counts = nullptr);

// Which proxy triangles shadow the new sun beside the caster.
enum class ProxyShadow {
  // Those the view does not contradict: a proxy triangle hit by more than max_lit_hits sun rays
  // from the view's lit pixels casts a shadow the photograph does not have, so it goes (the
  // thesis' lit-ray test of §4.1.2, applied to the proxy); the rest shadows as the proxy does.
  kUncontradicted,
  kWithoutData,  // only those without caster data in the view (NewSunOptions::observed_depth_tolerance)
  kAll,          // all of them (ablation: the proxy's errors come back)
  kNone,         // none (ablation: shadows from outside the view are lost)
};

// One caster for all views (beyond the thesis, issue 6 item 2): the union of the per-view casters,
// less what the lit pixels of the views refute. Per-view casters disagree where the proxy or a
// view's labels are wrong; a view that sees as lit what another view's caster would shadow refutes
// that part. The thesis' per-triangle count (ε = 3 rays) cannot be used across views: a caster
// triangle is half a pixel of its own view, so another view's lit rays cross it about once each;
// the crossings are therefore counted in the caster's own image, over a window of its pixels.
struct FusionView {
  const PixelLighting& lighting;  // covered, position_world, normal_world of the view
  const Mask& shadow_mask;        // the view's final shadow mask (ViewCaster::shadow_mask)
  // LitVote::kContinuous only (else unused; may be null): the view's v_sun (IntrinsicLayers::
  // visibility) and the pixels of its removed clusters (ViewCaster::moved_to_light).
  const Image* visibility = nullptr;
  const Mask* moved_to_light = nullptr;
  int min_cluster_pixels = 0;  // the view's stage-8 cluster minimum (kContinuous; 0: removed clusters weigh 1)
};

// How much one lit pixel's sun ray counts in the fusion's vote.
enum class LitVote {
  // 1 for every lit pixel (outside the shadow mask, i.e. v ≥ τ_s and not labelled shadow): a pixel
  // whose v crosses τ_s adds or removes a whole crossing in 25 windows at once (docs/casters.md).
  kThreshold,
  // smoothstep((v − τ_s) / (1 − τ_s)): 0 at the mask's edge, 1 at v = 1, so the vote moves with v
  // continuously across τ_s. Only where v decides the mask: pixels of removed clusters (session 7:
  // they must stay full evidence) and attached ones (n·ω ≤ kGrazingSunCosine, never in the mask,
  // their v near 0) count 1 as with kThreshold. Session 8, docs/casters.md "continuous lit-ray vote".
  kContinuous,
  // kContinuous's continuity with the threshold's evidence (session 9, docs/casters.md "narrow
  // vote"): the same two ramps, but narrow, so only pixels near a threshold lose weight.
  // A pixel where v decides the mask weighs smoothstep((v − τ_s) / narrow_v_ramp) (1 from
  // τ_s + narrow_v_ramp on); a removed cluster of s pixels smoothstep((m − s) / (narrow_cluster_ramp
  // · m)) with m its view's min_cluster_pixels (1 below (1 − narrow_cluster_ramp) · m, 0 at m, where
  // the cluster is kept); attached pixels 1; and a triangle goes when its window holds more than
  // narrow_max_lit. A ramp of 0 is the threshold's step on that side.
  kNarrow,
};

struct FusionOptions {
  int window_radius = 2;      // votes summed over (2r+1)² pixels of the caster's own view
  int max_lit_hits = 3;       // a triangle goes when its window holds more (weighted) lit-ray crossings
  double ray_offset = 1e-4;   // as CasterOptions::ray_offset
  LitVote lit_vote = LitVote::kNarrow;  // session 9 (docs/casters.md "narrow lit-ray vote"); was kThreshold
  double shadow_visibility = 0.8;  // τ_s of kContinuous and kNarrow, as CasterOptions::shadow_visibility
  // kNarrow only (see LitVote::kNarrow). v_ramp 0 (the step in v) by measurement: a ramp of 0.05
  // gave no lower swing at L0 and 0.01–0.02 dB less relit PSNR (docs/casters.md, session 9).
  double narrow_v_ramp = 0.0;
  double narrow_cluster_ramp = 0.25;
  double narrow_max_lit = 3.0;
};

// Whether `options`' kNarrow parameters are usable (finite; ramps in [0, 1], max_lit ≥ 0).
bool NarrowVoteValid(const FusionOptions& options);

// The weight of a lit pixel's ray under `options` (kContinuous, kNarrow: the smoothsteps above;
// kThreshold: 1). v outside [0, 1] is clamped; a non-finite v weighs 0.
double LitRayWeight(double v, const FusionOptions& options);

// The weight of each pixel of a removed small cluster of `size` pixels, its view's minimum being
// `min_cluster_pixels` (kContinuous: 1 − size/min; kNarrow: the narrow smoothstep; kThreshold, or
// no minimum given (≤ 0): 1).
double RemovedClusterWeight(size_t size, int min_cluster_pixels, const FusionOptions& options);

struct FusionCounts {
  size_t triangles_in = 0;        // sum over the views
  size_t triangles_removed = 0;
  size_t lit_rays = 0;
};

// `proxy` sets the ray offset (ray_offset × its bbox diagonal), as for the casters.
Mesh FuseCasters(const std::vector<const ViewCaster*>& casters, const std::vector<FusionView>& views,
                 const RayTracer& proxy, const Eigen::Vector3d& sun_direction,
                 const Eigen::Vector3d& up = Eigen::Vector3d::UnitZ(), const FusionOptions& options = {},
                 FusionCounts* counts = nullptr);

struct NewSunOptions {
  ProxyShadow proxy_shadow = ProxyShadow::kUncontradicted;
  int max_lit_hits = 3;        // ε for kUncontradicted, as CasterOptions::max_lit_hits
  int morphology_radius = 1;   // closing then opening with a (2r+1)² square, thesis §4.1.3
  double blur_sigma_px = 1.0;  // the "small Gaussian blur" (radius ceil(2σ)); 0 disables it
  double ray_offset = 1e-4;    // as CasterOptions::ray_offset
  // Rays are traced coarse to fine: one per trace_stride² block, every pixel only in blocks with a
  // block within trace_margin blocks that disagrees (NewSunVisibility::TraceCast). Stride 1 traces
  // every pixel. 1 MP at stride 2, margin 2: under 1/3 of the rays, 0.02 % of the pixels' shadow
  // flips (bench/caster_bench).
  int trace_stride = 2;
  int trace_margin = 2;
  // A proxy triangle "has caster data" in a view when the original-sun shadow of one of its vertices
  // or of its centroid (traced along −ω through the surfaces that face away from the sun, i.e. out of
  // the triangle's own solid, to the first one facing it) lands on a proxy point the view sees
  // (inside the image, on a covered pixel facing the sun,
  // within this fraction of the camera depth of the view's own point there): the photograph then
  // said whether it casts a shadow there, and the caster holds that answer. Triangles without data
  // (their shadow fell outside the image, on surfaces the view does not see, or into the sky) still
  // shadow the new sun, as the thesis' "shadow of the proxy where the caster has no data".
  double observed_depth_tolerance = 0.02;
};

// How much of v' the caster gives, against the proxy's own ray-cast visibility, for a sun moved
// from `photographed` to `new_sun` (issue 6, beyond the thesis): v' = α·v'_caster + (1 − α)·v'_proxy
// with α = clamp(1 − Δφ / zero_weight_azimuth_deg, 0, 1), Δφ the change of the sun's azimuth about
// `up` (1 for a sun at the zenith; zero_weight_azimuth_deg <= 0 disables the blend). Why the
// azimuth: the caster holds one depth per shadow pixel, seen from the photographed sun. Moving the
// sun in elevation keeps the plane of the shadow rays and the silhouettes that cast the shadow (a
// wall's or a pole's top edge), and the sheet moves it right; turning the sun in azimuth makes
// other sides of the occluders cast, which the sheet does not hold and the proxy, a whole 3-D
// (if damaged) mesh, does. Courtyard, same run, relit PSNR for α fixed at every sun: az+10 best
// near α = 0.8, az+40 near 0.35–0.5, el+15 near 0.8–1, el−15 at 1; for this rule, a flat optimum
// for zero_weight_azimuth_deg in 50–80 (az+10 / az+40 +0.43 / +1.19 dB over no blend at 60).
// A shadow the sun moved by is then partly soft where the two disagree: a hedge, measured to pay.
double CasterWeight(const Eigen::Vector3d& photographed, const Eigen::Vector3d& new_sun, const Eigen::Vector3d& up,
                    double zero_weight_azimuth_deg = 60.0);

struct NewSunStats {
  size_t domain_pixels = 0;      // covered pixels facing ω'
  size_t rays = 0;               // of them traced (NewSunOptions::trace_stride); 0 when α = 0 skips the caster
  size_t attached_pixels = 0;    // n · ω' <= 0
  size_t cast_pixels = 0;        // blocked rays, before morphology
  size_t shadow_pixels = 0;      // after closing and opening
  double rays_ms = 0.0;          // wall time of the phases (reported, never asserted)
  double morphology_ms = 0.0;
  double blur_ms = 0.0;
  double rays_cpu_ms = 0.0;      // process CPU time of the phases, all threads: on a shared machine
  double morphology_cpu_ms = 0.0;  // it says what the phase costs when the cores are free
  double blur_cpu_ms = 0.0;
  double caster_weight = 1.0;    // α of the proxy blend (CasterWeight; 1 without BlendWithProxy)
  size_t proxy_rays = 0;         // of the blended proxy (0 when α rounds to 1)
  double proxy_ms = 0.0, proxy_cpu_ms = 0.0;
};

// Everything of one view that does not depend on the new sun: the ray origins and normals of the
// covered pixels, and one scene (a RayTracer) holding the caster and the shadowing proxy triangles.
// Compute() then costs an occlusion ray per 2×2 block of covered pixels facing ω', and per pixel
// near where those disagree (16-ray packets; NewSunOptions::trace_stride), closing and opening on
// uint8 masks and one fused blur pass.
class NewSunVisibility {
 public:
  // shadow_mask: the caster's final shadow mask (ViewCaster::shadow_mask); covered pixels facing
  // the sun outside it are the lit pixels of kUncontradicted.
  NewSunVisibility(const Camera& camera, const PixelLighting& lighting, const RayTracer& proxy,
                   const Mesh& caster, const Mask& shadow_mask, const Eigen::Vector3d& original_sun,
                   const Eigen::Vector3d& up = Eigen::Vector3d::UnitZ(), const NewSunOptions& options = {});
  ~NewSunVisibility();
  NewSunVisibility(const NewSunVisibility&) = delete;
  NewSunVisibility& operator=(const NewSunVisibility&) = delete;

  // v' in [0, 1] per pixel (1 channel): 0 in cast or attached shadow, 1 lit and on uncovered pixels.
  // Throws Error for a non-finite or zero direction or a sun at or below the horizon.
  Image Compute(const Eigen::Vector3d& sun_direction, NewSunStats* stats = nullptr) const;
  // The same into `visibility`, reusing its buffer when it already has the view's size.
  void Compute(const Eigen::Vector3d& sun_direction, Image* visibility, NewSunStats* stats = nullptr) const;

  // Optional: relight relative to the photographed visibility v (the layers' v_sun, 1 channel, the
  // view's size, values in [0, 1]). Compute() then returns clamp(v + F(ω') − F(ω), 0, 1), F being
  // the filtered caster visibility above, so the photographed sun gives back v exactly (its soft
  // penumbrae too), a shadow the caster moves leaves and arrives as F says, and a shadow the caster
  // could not rebuild stays where it was photographed. Attached pixels (n·ω <= kGrazingSunCosine,
  // the layers' bound) have F(ω) = 0, so a new sun that lights them gives v' = clamp(v + F(ω')).
  // Measured and rejected (courtyard, issue 6, session 5): reading full shadow (v = 0) on a proxy
  // normal near edge-on, |n·ω| <= 0.2, as attached (normal turned edge-on, S_sun = 0, F(ω) = 0,
  // the sun term kept only where it exceeds the normal's error) gave az+10 +0.25..+0.58 dB and
  // relit shadow F1 .824 -> .851..857 but el+15 -0.08..-0.18 dB: wall/roof crease pixels whose
  // interpolated normal tilts to the sun light up. With GT v' and GT S_sun' on every attached-at-
  // photo pixel el-15 gains at most +0.03 dB: its error is R and S under the photographed shadow.
  // Re-measured after stage 7's labelled-shadow sunlight: the rule alone gives az+10 +0.00 dB (its
  // gain is gone; az+40 -0.12); leaving out pixels within 2 px of a proxy crease and those whose
  // interpolated normal faces the sun more than their face normal keeps every sun within ±0.02 dB
  // (+0.007 / -0.001 / +0.001 / +0.010), too little for its code and extra view-map render.
  // Throws Error on a size mismatch or a non-finite value.
  void SetPhotographedVisibility(const Image& visibility, const Eigen::Vector3d& original_sun);

  // Optional: v' = α·v'_caster + (1 − α)·v'_proxy with α = CasterWeight(original sun, ω', up,
  // zero_weight_azimuth_deg), v'_proxy the plain cast shadow of `proxy` (the whole proxy: what the
  // proxy-only baseline casts), traced coarse to fine as the caster's. At the photographed sun and
  // for moves in elevation only, α = 1: v' is unchanged and no proxy ray is traced; at α = 0 no
  // caster ray is (nor its morphology and blur), and v' is the proxy's alone.
  void BlendWithProxy(std::shared_ptr<const RayTracer> proxy, double zero_weight_azimuth_deg = 60.0);

  // Proxy triangles in the relight scene beside the caster (all with kAll, none with kNone).
  size_t proxy_triangles_without_data() const { return unobserved_triangles_; }

 private:
  struct Workspace;
  // Cast shadow of `scene` on the domain pixels into *cast (1 blocked), coarse to fine.
  void TraceCast(const RayTracer& scene, const Eigen::Vector3f& omega, std::vector<uint8_t>* cast,
                 size_t* rays) const;
  int width_ = 0, height_ = 0;
  NewSunOptions options_;
  Eigen::Vector3d up_;
  Mask covered_;
  Points3f origins_;   // per pixel (row y * width + x): point + offset · n; 0 off the proxy
  Points3f normals_;   // per pixel unit normal; 0 off the proxy
  size_t unobserved_triangles_ = 0;
  Image photographed_;           // v of the photo (empty: not relative)
  Image photographed_filtered_;  // F(ω) of the caster at the photographed sun
  std::unique_ptr<RayTracer> shadow_scene_;  // the caster + the shadowing proxy triangles; null if none
  Eigen::Vector3d original_sun_ = Eigen::Vector3d::UnitZ();
  std::shared_ptr<const RayTracer> blend_proxy_;  // BlendWithProxy; null: no blend
  double blend_zero_azimuth_deg_ = 60.0;
  std::unique_ptr<Workspace> workspace_;
};

}  // namespace sunshift
