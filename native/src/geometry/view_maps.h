// Per-view maps of the proxy seen through a camera: the G-buffer every later stage reads.
#pragma once

#include "core/image.h"
#include "core/progress.h"
#include "geometry/camera.h"
#include "geometry/raytracer.h"

namespace sunshift {

struct ViewMaps {
  Image depth_m;        // 1 channel: camera-frame z of the hit (along the optical axis); 0 on a miss
  Image normal_world;   // 3 channels: unit geometric normal of the hit triangle (mesh winding); 0 on a miss
  ImageI triangle_id;   // 1 channel: proxy triangle index, -1 where the ray through the pixel misses
  Image barycentric;    // 3 channels: weights of the hit triangle's vertices 0, 1, 2; 0 on a miss
};

// One ray through the centre of each pixel, (x + 0.5, y + 0.5) in COLMAP's convention, with lens
// distortion undone. Pixels whose ray cannot be formed (undistortion fails) count as misses.
ViewMaps RenderViewMaps(const RayTracer& tracer, const Camera& camera,
                        const Progress& progress = Progress());

}  // namespace sunshift
