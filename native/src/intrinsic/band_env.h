// Between stages 6 and 7 of one view (issue #5, beyond thesis §3.4.2): S_sky and S_ind on the band
// along the shadow boundaries gathered per pixel through the proxy, instead of the barycentric splat
// of the vertex values. The true S_env dips next to a caster (the caster hides part of the sky and of
// the indirect light), and a cast shadow's side of its boundary is the caster's side: the splat over
// triangles many pixels wide smooths that gradient away, so the photo's extra darkening on the shadow
// side reads as lost sun in stage 7's penumbra re-solve (docs/solvers.md, "Penumbra blend").
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "geometry/raytracer.h"
#include "intrinsic/layers.h"
#include "lighting/envmap.h"
#include "lighting/irradiance.h"

namespace sunshift {

// Off by default (`decompose --band-env-px N` turns it on), from the numbers: on the courtyard
// (same run, band 10 px) shadow F1 0.9318 -> 0.9319, reflectance LMSE 0.0108 -> 0.0107, relit PSNR
// az+10 / az+40 / el+15 / el-15 -0.02 / -0.01 / +0.05 / -0.06 dB, decompose time x2; proxy levels
// 0 / 1 / 3 LMSE 0.0094 / 0.0113 / 0.0178 -> 0.0090 / 0.0110 / 0.0178, relit within 0.07 dB. Its ceiling is
// small too: the GT's S_env on the band (an oracle) gives F1 0.9328, LMSE 0.0097 and relit PSNR
// within 0.05 dB; on every covered pixel 0.9331, 0.0071, within 0.06 dB (docs/solvers.md).
struct BandEnvOptions {
  bool enabled = false;
  // The band: covered pixels within this many 4-neighbour steps of a boundary of v < 0.5 between
  // sun-facing pixels (stage 7's pairs walk <= 8 px, its labelled-shadow re-solve reaches 10 steps
  // from a pair pixel).
  int band_px = 10;
  // The gathered value replaces the splat fully up to band_px - feather_px steps, then fades to the
  // splat linearly, so the band leaves no seam.
  int feather_px = 3;
};

struct BandEnvResult {
  size_t pixels = 0;            // pixels whose S_env was gathered
  size_t rays_traced = 0;
  Eigen::Vector3d mean_log_ratio = Eigen::Vector3d::Zero();  // gathered / splat on the band, per channel
  std::string message;
};

// Replaces layers->sky_shading and ->indirect_shading on the band by the stage-3 estimator
// (GatherEnvShading with `irradiance`'s rays and seed; stream (view_index + 1) << 32 | pixel), at the
// pixel's point and interpolated normal from `lighting`; R = I / S_tot again. The visibility, S_sun
// and the pixels off the band are not touched. `radiance`: the photo.
BandEnvResult GatherBandEnvShading(const RayTracer& tracer, const Image& radiance, const PixelLighting& lighting,
                                   const Points3f& vertex_radiance, const std::vector<int>& view_count,
                                   const EnvironmentMap& env, const IrradianceOptions& irradiance, size_t view_index,
                                   const BandEnvOptions& options, IntrinsicLayers* layers);

}  // namespace sunshift
