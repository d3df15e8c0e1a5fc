// `sunshift info`: what a scene folder holds, as text for people and JSON for scripts.
#pragma once

#include <string>

#include "core/progress.h"
#include "io/scene.h"

namespace sunshift {

// Views, resolutions, camera models, proxy statistics, sun direction, and per view the fraction
// of pixels that see the proxy (a view that sees none of it is flagged).
std::string DescribeSceneText(const Scene& scene, const Progress& progress = Progress());
std::string DescribeSceneJson(const Scene& scene, const Progress& progress = Progress());

}  // namespace sunshift
