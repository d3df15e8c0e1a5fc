// Test helper: a constant-radiance environment map, the lighting and band-S_env tests' one sky.
#pragma once

#include <Eigen/Core>

#include "lighting/envmap.h"

namespace sunshift::testing {

// A lat-long map (64 x 32, frame = identity, up = +z) of constant radiance, every texel observed;
// `sky_above` marks the texels above the horizon as sky, the rest as observed non-sky.
inline EnvironmentMap ConstantEnv(const Eigen::Vector3f& radiance, bool sky_above = true) {
  EnvironmentMap env;
  env.width = 64;
  env.height = 32;
  env.radiance.Resize(env.width, env.height, 3);
  env.sky.Resize(env.width, env.height, 1, 0);
  env.observed.Resize(env.width, env.height, 1, 1);
  for (int y = 0; y < env.height; ++y)
    for (int x = 0; x < env.width; ++x) {
      for (int c = 0; c < 3; ++c) env.radiance.at(x, y, c) = radiance[c];
      env.sky.at(x, y) = sky_above && env.Direction(x, y).z() > 0.0;
    }
  return env;
}

}  // namespace sunshift::testing
