// `sunshift decompose`: the pipeline stages in order, their outputs written to the out folder.
// So far stages 1–4 (gather, environment, irradiance, sun colour), the proxy-only layers, and
// optionally stage 5 (shadow labels, experimental); stages 6–7 are not built.
#pragma once

#include <nlohmann/json.hpp>
#include <string>

#include "core/progress.h"
#include "intrinsic/layers.h"
#include "intrinsic/pixel_layers.h"
#include "intrinsic/shadow_labels.h"
#include "io/scene.h"
#include "lighting/envmap.h"
#include "lighting/gather.h"
#include "lighting/irradiance.h"
#include "lighting/sun_color.h"
#include "relight/caster.h"

namespace sunshift {

struct DecomposeOptions {
  std::string out_dir;
  GatherOptions gather;
  MainPlaneOptions main_plane;
  EnvMapOptions environment;
  IrradianceOptions irradiance;
  PixelLightingOptions pixels;
  SunColorOptions sun_color;
  ShadowLabelOptions shadow_labels;
  PixelLayersOptions pixel_layers;
  // Stage 5 is wired but not the default: on the bundled courtyard its labels score shadow F1
  // 0.65 against 0.835 for the proxy's own visibility (0.69 with the true L_sun), so the layers
  // keep the proxy's visibility until the labelling beats it (`--label-shadows` to run it).
  bool label_shadows = false;
  CasterOptions caster;  // stage 8
};

// Runs the stages and writes: out/proxy_colored.ply, out/envmap.exr, out/layers/<view>.exr,
// out/baselines/proxy_only/<view>.exr, out/lighting.json. Returns the lighting report.
nlohmann::json Decompose(const Scene& scene, const DecomposeOptions& options, const Progress& progress = Progress());

}  // namespace sunshift
