// `sunshift decompose`: the pipeline stages in order, their outputs written to the out folder.
// So far stages 1–4 (gather, environment, irradiance, sun colour) and the proxy-only layers.
#pragma once

#include <nlohmann/json.hpp>
#include <string>

#include "core/progress.h"
#include "intrinsic/layers.h"
#include "io/scene.h"
#include "lighting/envmap.h"
#include "lighting/gather.h"
#include "lighting/irradiance.h"
#include "lighting/sun_color.h"

namespace sunshift {

struct DecomposeOptions {
  std::string out_dir;
  GatherOptions gather;
  MainPlaneOptions main_plane;
  EnvMapOptions environment;
  IrradianceOptions irradiance;
  PixelLightingOptions pixels;
  SunColorOptions sun_color;
};

// Runs the stages and writes: out/proxy_colored.ply, out/envmap.exr, out/layers/<view>.exr,
// out/baselines/proxy_only/<view>.exr, out/lighting.json. Returns the lighting report.
nlohmann::json Decompose(const Scene& scene, const DecomposeOptions& options, const Progress& progress = Progress());

}  // namespace sunshift
