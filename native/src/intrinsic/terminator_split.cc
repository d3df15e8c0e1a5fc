#include "intrinsic/terminator_split.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <vector>

#include "core/error.h"
#include "core/median.h"

namespace sunshift {
namespace {

// Pixels within radius (Chebyshev) of a set pixel: separable running dilation, rows then columns.
Mask Dilate(const Mask& set, int radius) {
  const int w = set.width(), h = set.height();
  Mask rows(w, h, 1, 0), out(w, h, 1, 0);
  for (int y = 0; y < h; ++y) {
    int last = -1 - radius;
    for (int x = 0; x < w; ++x) {
      if (set.at(x, y)) last = x;
      if (x - last <= radius) rows.at(x, y) = 1;
    }
    last = w + radius;
    for (int x = w - 1; x >= 0; --x) {
      if (set.at(x, y)) last = x;
      if (last - x <= radius) rows.at(x, y) = 1;
    }
  }
  for (int x = 0; x < w; ++x) {
    int last = -1 - radius;
    for (int y = 0; y < h; ++y) {
      if (rows.at(x, y)) last = y;
      if (y - last <= radius) out.at(x, y) = 1;
    }
    last = h + radius;
    for (int y = h - 1; y >= 0; --y) {
      if (rows.at(x, y)) last = y;
      if (last - y <= radius) out.at(x, y) = 1;
    }
  }
  return out;
}

}  // namespace

TerminatorSplitResult SplitAtPhotoTerminator(const Image& rgb, const Mask& mask, const Image& labels,
                                             const Image& sun_cosine, const TerminatorSplitOptions& options) {
  if (options.zone_px < 0 || options.reference_radius_px < 1 || !(options.chroma_tolerance > 0) ||
      !(options.min_contrast >= 1))
    throw Error(Format("terminator split: zone_px >= 0, reference_radius_px >= 1, chroma_tolerance > 0 and "
                       "min_contrast >= 1 expected, got ", options.zone_px, ", ", options.reference_radius_px, ", ",
                       options.chroma_tolerance, ", ", options.min_contrast));
  if (rgb.channels() != 3 || mask.channels() != 1 || labels.channels() != 1 || sun_cosine.channels() != 1 ||
      !mask.SameSize(rgb) || !labels.SameSize(rgb) || !sun_cosine.SameSize(rgb))
    throw InternalError("SplitAtPhotoTerminator: photo, mask, labels and cosine must share one size");
  const int w = rgb.width(), h = rgb.height();
  const size_t n = rgb.pixel_count();
  TerminatorSplitResult out;
  out.pixel_labels = labels;

  // Per pixel: usable (in the mask, finite photo), luminance, log-chromaticity (as stage 6's).
  std::vector<uint8_t> usable(n, 0);
  std::vector<float> luminance(n, 0.0f);
  std::vector<std::array<float, 3>> chroma(n, {0.0f, 0.0f, 0.0f});
  Mask facing(w, h, 1, 0);
  for (size_t p = 0; p < n; ++p) {
    if (!mask.values()[p]) continue;
    const float* i = rgb.data() + p * 3;
    const float cosine = sun_cosine.values()[p];
    if (!std::isfinite(i[0]) || !std::isfinite(i[1]) || !std::isfinite(i[2]) || !std::isfinite(cosine)) continue;
    usable[p] = 1;
    facing.values()[p] = !(cosine > 0.0f);
    luminance[p] = 0.2126f * i[0] + 0.7152f * i[1] + 0.0722f * i[2];
    float l[3];
    for (int c = 0; c < 3; ++c) l[c] = std::log(std::max(0.0f, i[c]) + 1e-4f);
    const float mean = (l[0] + l[1] + l[2]) / 3.0f;
    for (int c = 0; c < 3; ++c) chroma[p][c] = l[c] - mean;
  }
  const Mask zone = Dilate(facing, options.zone_px);

  const int r = options.reference_radius_px;
  const float tolerance = static_cast<float>(options.chroma_tolerance);
  std::vector<float> shadow_levels, lit_levels;
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const size_t p = static_cast<size_t>(y) * w + x;
      if (!usable[p] || labels.values()[p] != 0.0f || !zone.values()[p]) continue;
      ++out.candidates;
      shadow_levels.clear();
      lit_levels.clear();
      for (int qy = std::max(0, y - r); qy <= std::min(h - 1, y + r); ++qy)
        for (int qx = std::max(0, x - r); qx <= std::min(w - 1, x + r); ++qx) {
          const size_t q = static_cast<size_t>(qy) * w + qx;
          if (q == p || !usable[q]) continue;
          const float label = labels.values()[q];
          const bool shadow = label == 0.0f, lit = label == 1.0f && !facing.values()[q];
          if (!shadow && !lit) continue;
          const float d = std::abs(chroma[q][0] - chroma[p][0]) + std::abs(chroma[q][1] - chroma[p][1]) +
                          std::abs(chroma[q][2] - chroma[p][2]);
          if (!(d < tolerance)) continue;
          (shadow ? shadow_levels : lit_levels).push_back(luminance[q]);
        }
      if (shadow_levels.empty() || lit_levels.empty()) continue;
      const float shadow_level = Median(&shadow_levels), lit_level = Median(&lit_levels);
      if (!(lit_level > shadow_level && lit_level >= static_cast<float>(options.min_contrast) * shadow_level)) continue;
      ++out.with_references;
      // v = (I_p − I_s) / (I_l − I_s) ≥ ½ without a division: I_l − I_s > 0 here.
      if (luminance[p] >= 0.5f * (shadow_level + lit_level)) {
        out.pixel_labels.values()[p] = 1.0f;
        ++out.to_light;
      }
    }
  out.message = Format("terminator split: ", out.candidates, " shadow px in the proxy's terminator zone, ",
                       out.with_references, " with lit and shadow references, ", out.to_light, " to light");
  return out;
}

}  // namespace sunshift
