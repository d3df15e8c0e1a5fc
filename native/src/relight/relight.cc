#include "relight/relight.h"

#include "core/error.h"

namespace sunshift {

Image Recombine(const Image& input, const Mask& covered, const IntrinsicLayers& layers, const Image& new_visibility,
                const Image& new_cosine, const Eigen::Vector3d& sun_color, const RelightWeights& weights) {
  if (!input.SameSize(layers.reflectance) || !input.SameSize(new_visibility) || !input.SameSize(new_cosine))
    throw InternalError("Recombine: inputs differ in size");
  Image out = input;
  for (size_t p = 0; p < input.pixel_count(); ++p) {
    if (!covered.values()[p]) continue;
    const double sun = weights.sun * new_visibility.values()[p] * new_cosine.values()[p];
    for (int c = 0; c < 3; ++c) {
      const size_t i = p * 3 + c;
      const double shading = weights.indirect * layers.indirect_shading.values()[i] +
                             weights.sky[c] * layers.sky_shading.values()[i] + sun * sun_color[c];
      out.values()[i] = static_cast<float>(layers.reflectance.values()[i] * shading);
    }
  }
  return out;
}

}  // namespace sunshift
