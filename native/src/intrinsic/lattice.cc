#include "intrinsic/lattice.h"

#include <algorithm>
#include <vector>

#include "core/error.h"

namespace sunshift {

Mask AlternatingPixels(const Image& binary, const Mask& domain, const AlternationOptions& options) {
  const int w = binary.width(), h = binary.height(), half = options.half_length_px;
  if (binary.channels() != 1 || domain.channels() != 1 || !domain.SameSize(binary))
    throw InternalError("AlternatingPixels: binary and domain must be one-channel images of one size");
  if (half < 1 || options.min_transitions < 1)
    throw Error(Format("lattice alternation: half_length_px and min_transitions must be >= 1, got ", half, " and ",
                       options.min_transitions));
  const auto shadow = [&](int x, int y) { return binary.at(x, y) < 0.5f; };
  // Prefix sums of the changes between domain neighbours: row_sum[y][x] counts the changes between
  // (i, y) and (i + 1, y) for i < x; col_sum likewise down the columns.
  std::vector<int> row_sum(static_cast<size_t>(w + 1) * h, 0), col_sum(static_cast<size_t>(h + 1) * w, 0);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const bool change = x + 1 < w && domain.at(x, y) && domain.at(x + 1, y) && shadow(x, y) != shadow(x + 1, y);
      const size_t i = static_cast<size_t>(y) * (w + 1) + x;
      row_sum[i + 1] = row_sum[i] + change;
    }
  for (int x = 0; x < w; ++x)
    for (int y = 0; y < h; ++y) {
      const bool change = y + 1 < h && domain.at(x, y) && domain.at(x, y + 1) && shadow(x, y) != shadow(x, y + 1);
      const size_t i = static_cast<size_t>(x) * (h + 1) + y;
      col_sum[i + 1] = col_sum[i] + change;
    }
  Mask alternating(w, h, 1, 0);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      if (!domain.at(x, y)) continue;
      // Changes between the pixel pairs inside [x − half, x + half] (and likewise in y).
      const int x0 = std::max(0, x - half), x1 = std::min(w - 1, x + half);
      const int y0 = std::max(0, y - half), y1 = std::min(h - 1, y + half);
      const size_t r = static_cast<size_t>(y) * (w + 1), c = static_cast<size_t>(x) * (h + 1);
      const int along_row = row_sum[r + x1] - row_sum[r + x0];
      const int along_col = col_sum[c + y1] - col_sum[c + y0];
      alternating.at(x, y) = std::max(along_row, along_col) >= options.min_transitions;
    }
  return alternating;
}

LatticeLiftResult LiftLatticeShadowCap(const Image& radiance, const Mask& covered, const Image& shadow_fit,
                                       const LatticeLiftOptions& options, IntrinsicLayers* layers) {
  LatticeLiftResult out;
  if (!(options.min_fit >= 0.5f && options.min_fit <= 1.0f))
    throw Error(Format("lattice lift: 0.5 <= min_fit <= 1 expected, got ", options.min_fit));
  if (!options.enabled) {
    out.message = "off";
    return out;
  }
  if (shadow_fit.empty()) {
    out.message = "no labelled-shadow fit from stage 7: nothing to lift";
    return out;
  }
  Image& v = layers->visibility;
  if (!shadow_fit.SameSize(v) || shadow_fit.channels() != 1 || !covered.SameSize(v) || !radiance.SameSize(v))
    throw InternalError("LiftLatticeShadowCap: images of different sizes");
  const int w = v.width(), h = v.height();
  // The visibility the photo asks for: the uncapped fit where stage 7 made one, v elsewhere.
  Image asked = v;
  Mask sunward(w, h, 1, 0);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const float* sun = layers->sun_shading.pixel(x, y);
      sunward.at(x, y) = covered.at(x, y) && sun[0] + sun[1] + sun[2] > 0.0f;
      if (shadow_fit.at(x, y) >= 0.0f) asked.at(x, y) = shadow_fit.at(x, y);
    }
  const Mask alternating = AlternatingPixels(asked, sunward, options.alternation);
  for (size_t p = 0; p < alternating.pixel_count(); ++p) {
    if (!alternating.values()[p]) continue;
    ++out.alternating_pixels;
    const float fit = shadow_fit.values()[p];
    if (!(fit >= options.min_fit) || !(fit > v.values()[p])) continue;
    v.values()[p] = fit;
    ++out.lifted;
  }
  if (out.lifted > 0) DivideReflectance(radiance, *layers, &layers->reflectance);
  out.message = Format(out.alternating_pixels, " px where the fitted visibility alternates, ", out.lifted,
                       " labelled-shadow px given their uncapped fit");
  return out;
}

}  // namespace sunshift
