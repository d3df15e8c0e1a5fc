#include "intrinsic/thin_shadows.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include <Eigen/Core>

#include "core/error.h"

namespace sunshift {

namespace {

// Rec. 709 luminance of linear RGB: picks the line direction in which p is darkest.
constexpr float kLuminance[3] = {0.2126f, 0.7152f, 0.0722f};

// The 4 line directions, as the step across the line (x, y): references at p ± k·step.
constexpr int kAcross[4][2] = {{1, 0}, {1, 1}, {0, 1}, {-1, 1}};

struct Decision {
  int pixel;
  float visibility;
};

}  // namespace

ThinShadowResult DetectThinShadows(const Image& rgb, const Mask& valid, const PixelLighting& lighting,
                                   IntrinsicLayers* layers, const ThinShadowOptions& options) {
  if (options.reference_offset_px < 1 || !(options.max_visibility > 0 && options.max_visibility <= 1) ||
      !(options.colour_fit_ratio > 0) || !(options.min_reference > 0))
    throw Error(Format("thin shadows: reference_offset_px >= 1, max_visibility in (0, 1], colour_fit_ratio > 0 "
                       "and min_reference > 0 expected, got ", options.reference_offset_px, ", ",
                       options.max_visibility, ", ", options.colour_fit_ratio, ", ", options.min_reference));
  SUNSHIFT_CHECK(layers != nullptr);
  IntrinsicLayers& l = *layers;
  const int w = rgb.width(), h = rgb.height();
  CheckPostPassInputs(rgb, valid, lighting, l, "DetectThinShadows");

  // Sun-facing, usable, labelled-light pixels: candidates and references alike.
  const size_t n = rgb.pixel_count();
  std::vector<uint8_t> lit(n, 0);
  for (size_t p = 0; p < n; ++p) {
    if (!lighting.covered.values()[p] || !valid.values()[p] || !(lighting.sun_cosine.values()[p] > 0.0f) ||
        !(l.visibility.values()[p] >= 0.5f))
      continue;
    const float* i = rgb.values().data() + p * 3;
    lit[p] = std::isfinite(i[0]) && std::isfinite(i[1]) && std::isfinite(i[2]);
  }

  ThinShadowResult out;
  std::vector<Decision> decisions;
  const int k = options.reference_offset_px;
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const size_t p = static_cast<size_t>(y) * w + x;
      if (!lit[p]) continue;
      // s_c: the sun's share of the light at p; no sun, no test.
      Eigen::Vector3f share;
      bool sunny = true;
      for (int c = 0; c < 3 && sunny; ++c) {
        const float sun = l.sun_shading.values()[p * 3 + c];
        const float total = sun + l.sky_shading.values()[p * 3 + c] + l.indirect_shading.values()[p * 3 + c];
        sunny = sun > 0.0f && std::isfinite(total) && total > options.min_reference;
        if (sunny) share[c] = sun / total;
      }
      if (!sunny) continue;
      const float* ip = rgb.pixel(x, y);
      const float cosine = lighting.sun_cosine.values()[p];
      // The darkest of the 4 directions with both references lit.
      Eigen::Vector3f ratio = Eigen::Vector3f::Zero();
      float darkest = 0.0f, cosine_change = 0.0f;
      bool any = false;
      for (const auto& step : kAcross) {
        const int ax = x + k * step[0], ay = y + k * step[1], bx = x - k * step[0], by = y - k * step[1];
        if (ax < 0 || ay < 0 || bx < 0 || by < 0 || ax >= w || ay >= h || bx >= w || by >= h) continue;
        if (!lit[static_cast<size_t>(ay) * w + ax] || !lit[static_cast<size_t>(by) * w + bx]) continue;
        const float* ia = rgb.pixel(ax, ay);
        const float* ib = rgb.pixel(bx, by);
        Eigen::Vector3f r;
        bool ok = true;
        for (int c = 0; c < 3 && ok; ++c) {
          const float reference = 0.5f * (ia[c] + ib[c]);
          ok = reference > options.min_reference;
          if (ok) r[c] = ip[c] / reference;
        }
        if (!ok) continue;
        const float luminance = kLuminance[0] * r[0] + kLuminance[1] * r[1] + kLuminance[2] * r[2];
        if (!any || luminance < darkest) {
          darkest = luminance;
          ratio = r;
          any = true;
          const float ca = lighting.sun_cosine.values()[static_cast<size_t>(ay) * w + ax];
          const float cb = lighting.sun_cosine.values()[static_cast<size_t>(by) * w + bx];
          cosine_change = std::max(std::abs(ca - cosine), std::abs(cb - cosine)) / cosine;
        }
      }
      if (!any) continue;
      ++out.candidates;
      // Shadow fit ℓ = a·s against a neutral albedo change ℓ = b·1.
      const Eigen::Vector3f loss = Eigen::Vector3f::Ones() - ratio;
      const float a = loss.dot(share) / std::max(share.squaredNorm(), 1e-12f);
      const float visibility = 1.0f - a;
      // A reference whose sun cosine differs from p's by a fraction δ darkens p by δ·s without any
      // shadow, i.e. moves the fitted v by up to δ: the decision must hold in that worst case.
      if (!(visibility + cosine_change < options.max_visibility)) continue;
      const float shadow_residual = (loss - a * share).norm();
      const float albedo_residual = (loss - Eigen::Vector3f::Constant(loss.mean())).norm();
      if (!(shadow_residual < options.colour_fit_ratio * albedo_residual)) continue;
      decisions.push_back({static_cast<int>(p), std::max(0.0f, visibility)});
    }

  double sum = 0;
  for (const Decision& d : decisions) {
    const size_t p = static_cast<size_t>(d.pixel);
    l.visibility.values()[p] = d.visibility;
    l.shadow_label.values()[p] = 0.0f;
    for (int c = 0; c < 3; ++c) {
      // R = I / S_tot as DivideReflectance: guarded, clamped.
      const size_t i = p * 3 + c;
      const float total = d.visibility * l.sun_shading.values()[i] + l.sky_shading.values()[i] + l.indirect_shading.values()[i];
      const float r = total > 1e-6f ? rgb.values()[i] / total : 0.0f;
      l.reflectance.values()[i] = std::isfinite(r) ? std::clamp(r, 0.0f, kMaxReflectance) : 0.0f;
    }
    sum += d.visibility;
  }
  out.found = static_cast<int>(decisions.size());
  out.mean_visibility = out.found > 0 ? sum / out.found : 0.0;
  out.message = Format("thin shadows: ", out.found, " of ", out.candidates,
                       " sun-facing lit px relabelled shadow (sun/sky colour fit), mean v ", out.mean_visibility);
  return out;
}

}  // namespace sunshift
