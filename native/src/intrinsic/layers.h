// Per-pixel intrinsic layers of one view (DESIGN.md "Outputs": out/layers/<name>.exr) and the
// proxy-only estimate of them: vertex shadings splatted to pixels, visibility by ray casting the
// proxy, R = I / S (the thesis' "step 2" reflectance, before labelling and refinement).
#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

#include "core/image.h"
#include "geometry/raytracer.h"
#include "geometry/view_maps.h"
#include "io/scene.h"
#include "lighting/irradiance.h"

namespace sunshift {

// Reflectance is clamped to [0, kMaxReflectance]: albedo above 1 is not physical and only
// appears where shading is underestimated (unreconstructed occluders, wrong normals).
constexpr float kMaxReflectance = 1.0f;

// n·ω at or below this is attached shadow (v = 0, S_sun = 0), as n·ω <= 0 is: the sun then adds
// under 0.1 % of L_sun, which no photo resolves; the GT generator uses the same bound (COS_MIN in
// samples/generate/gt_layers.py). Without it an edge-on wall splits into lit and shadow by the sign
// of the round-off in its normal and the labels, which have no evidence there, follow the lit half.
constexpr float kGrazingSunCosine = 1e-3f;

// What the proxy says about the light at each pixel of a view.
struct PixelLighting {
  Mask covered;            // 1 where the proxy is seen
  Image normal_world;      // 3 ch: interpolated vertex normal (or the triangle's, see options)
  Image position_world;    // 3 ch
  Image sun_cosine;        // 1 ch: max(0, n · ω_sun)
  Image visibility;        // 1 ch: shadow ray from the pixel's point: 1 lit, 0 shadow (ṽ)
  Image sky_shading;       // 3 ch: S_sky interpolated from the vertices
  Image indirect_shading;  // 3 ch: S_ind interpolated from the vertices
};

struct PixelLightingOptions {
  bool smooth_normals = true;  // interpolate vertex normals (MVS proxies are noisy per triangle)
  double ray_offset = 1e-4;    // fraction of the bbox diagonal
};

PixelLighting SplatVertexLighting(const RayTracer& tracer, const Camera& camera, const ViewMaps& maps,
                                  const Points3f& vertex_normals, const VertexIrradiance& irradiance,
                                  const Eigen::Vector3d& sun_direction, const PixelLightingOptions& options = {});

// Per-pixel visibility of a sun direction from the proxy at the view's points (1 lit, 0 shadow,
// 0 where n · ω <= 0), and that cosine.
void ProxySunVisibility(const RayTracer& tracer, const PixelLighting& lighting, const Eigen::Vector3d& sun_direction,
                        double ray_offset, Image* visibility, Image* cosine);

struct IntrinsicLayers {
  Image reflectance;       // 3 ch, in [0, kMaxReflectance]
  Image sun_shading;       // 3 ch, unshadowed: L_sun · max(0, n · ω)
  Image sky_shading;       // 3 ch
  Image indirect_shading;  // 3 ch
  Image visibility;        // 1 ch in [0, 1]; 1 on pixels the proxy does not cover
  Image shadow_label;      // 1 ch: 0 shadow, 1 light, 0.5 unlabelled
};

// R = I / (v·S_sun + S_sky + S_ind) with the proxy's v; uncovered pixels get R = 0, shadings 0,
// v = 1 and label 0.5. Shadow labels are left unlabelled (0.5): no labelling has run.
IntrinsicLayers ProxyOnlyLayers(const View& view, const PixelLighting& lighting, const Eigen::Vector3d& sun_color);

// The check every post-pass on a view's finished layers makes (thin and window shadows): the photo
// (3 ch), its valid mask, the proxy's lighting and all layers share one size, with the layers'
// channel counts; otherwise an InternalError naming `who` (a caller's bug, not bad input).
void CheckPostPassInputs(const Image& rgb, const Mask& valid, const PixelLighting& lighting,
                         const IntrinsicLayers& layers, const char* who);

// R = I / S per channel with a guarded denominator and the reflectance clamp.
void DivideReflectance(const Image& radiance, const IntrinsicLayers& shading_source, Image* reflectance);

// Channels of out/layers/<name>.exr, in file order.
std::vector<std::string> LayerChannelNames();
Image PackLayers(const IntrinsicLayers& layers);

}  // namespace sunshift
