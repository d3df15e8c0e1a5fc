// Stage 9's shading formula (DESIGN.md): out = R·(w_ind·S_ind + w_sky·S_sky + w_sun·v'·S_sun').
// The weights' derivation from the sun elevation (thesis Alg. 1) and the caster-based v' come with
// the relighting stage; this is the recombination both the method and the baselines go through.
#pragma once

#include <Eigen/Core>

#include "core/image.h"
#include "intrinsic/layers.h"

namespace sunshift {

struct RelightWeights {
  double sun = 1.0;                                   // w_sun
  Eigen::Vector3d sky = Eigen::Vector3d::Ones();      // w_sky (per channel: reddening)
  double indirect = 1.0;                              // w_ind
};

// new_visibility, new_cosine: v' and max(0, n·ω') per pixel (1 channel); sun_color: L_sun.
// Pixels the proxy does not cover (`covered` = 0: sky, unreconstructed) keep the input radiance.
Image Recombine(const Image& input, const Mask& covered, const IntrinsicLayers& layers, const Image& new_visibility,
                const Image& new_cosine, const Eigen::Vector3d& sun_color, const RelightWeights& weights = {});

}  // namespace sunshift
