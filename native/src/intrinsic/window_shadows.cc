#include "intrinsic/window_shadows.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "core/error.h"
#include "core/median.h"

namespace sunshift {

namespace {

struct Decision {
  size_t pixel;
  float visibility;
};

}  // namespace

WindowShadowResult DetectWindowShadows(const Image& rgb, const Mask& valid, const PixelLighting& lighting,
                                       IntrinsicLayers* layers, const WindowShadowOptions& options) {
  const WindowShadowOptions& o = options;
  if (!(o.darkness_ratio > 0 && o.darkness_ratio < 1) || o.surround_radius_px < 1 || o.min_pixels < 1 ||
      o.max_pixels < o.min_pixels || !(o.min_fill >= 0 && o.min_fill <= 1) ||
      !(o.min_ring_sun_facing >= 0 && o.min_ring_sun_facing <= 1) ||
      !(o.min_lit_fraction >= 0 && o.min_lit_fraction <= 1) || !(o.min_sun_share >= 0 && o.min_sun_share < 1) ||
      !(o.min_reference > 0) || !(o.min_ring_shadow > 0 && o.min_ring_shadow <= 1))
    throw Error(Format("window shadows: darkness_ratio in (0, 1), surround_radius_px >= 1, 1 <= min_pixels <= "
                       "max_pixels, min_fill, min_ring_sun_facing and min_lit_fraction in [0, 1], min_sun_share "
                       "in [0, 1), min_reference > 0 and min_ring_shadow in (0, 1] expected, got ", o.darkness_ratio, ", ",
                       o.surround_radius_px, ", ", o.min_pixels, ", ", o.max_pixels, ", ", o.min_fill, ", ",
                       o.min_ring_sun_facing, ", ", o.min_lit_fraction, ", ", o.min_sun_share, ", ", o.min_reference,
                       ", ", o.min_ring_shadow));
  SUNSHIFT_CHECK(layers != nullptr);
  IntrinsicLayers& l = *layers;
  const int w = rgb.width(), h = rgb.height();
  CheckPostPassInputs(rgb, valid, lighting, l, "DetectWindowShadows");

  // Sun-facing usable pixels and their R luminance (mean of the channels).
  const size_t n = rgb.pixel_count();
  std::vector<uint8_t> sun(n, 0);
  std::vector<float> rlum(n, 0.0f);
  for (size_t p = 0; p < n; ++p) {
    if (!lighting.covered.values()[p] || !valid.values()[p] || !(lighting.sun_cosine.values()[p] > kGrazingSunCosine))
      continue;
    bool finite = std::isfinite(l.visibility.values()[p]);
    for (int c = 0; c < 3; ++c)
      finite = finite && std::isfinite(rgb.values()[p * 3 + c]) && std::isfinite(l.reflectance.values()[p * 3 + c]) &&
               std::isfinite(l.sun_shading.values()[p * 3 + c]) && std::isfinite(l.sky_shading.values()[p * 3 + c]) &&
               std::isfinite(l.indirect_shading.values()[p * 3 + c]);
    if (!finite) continue;
    sun[p] = 1;
    const float* r = l.reflectance.values().data() + p * 3;
    rlum[p] = (r[0] + r[1] + r[2]) / 3.0f;
  }

  // The surroundings' mean R by summed-area tables over the sun-facing pixels.
  const size_t sw = static_cast<size_t>(w) + 1;
  std::vector<double> sum_r(sw * (h + 1), 0.0), sum_n(sw * (h + 1), 0.0);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const size_t p = static_cast<size_t>(y) * w + x, q = (y + 1) * sw + x + 1;
      sum_r[q] = sum_r[q - 1] + sum_r[q - sw] - sum_r[q - sw - 1] + (sun[p] ? rlum[p] : 0.0);
      sum_n[q] = sum_n[q - 1] + sum_n[q - sw] - sum_n[q - sw - 1] + sun[p];
    }
  std::vector<uint8_t> dark(n, 0);
  const int rad = o.surround_radius_px;
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const size_t p = static_cast<size_t>(y) * w + x;
      if (!sun[p]) continue;
      const size_t x0 = std::max(0, x - rad), x1 = std::min(w, x + rad + 1);
      const size_t y0 = std::max(0, y - rad), y1 = std::min(h, y + rad + 1);
      const double count = sum_n[y1 * sw + x1] - sum_n[y0 * sw + x1] - sum_n[y1 * sw + x0] + sum_n[y0 * sw + x0];
      const double total = sum_r[y1 * sw + x1] - sum_r[y0 * sw + x1] - sum_r[y1 * sw + x0] + sum_r[y0 * sw + x0];
      dark[p] = count > 0 && total > 0 && rlum[p] < o.darkness_ratio * (total / count);
    }

  WindowShadowResult out;
  std::vector<Decision> decisions;
  std::vector<int> component(n, -1);
  std::vector<size_t> pixels, stack;
  std::vector<float> values;
  int label = 0;
  for (size_t seed = 0; seed < n; ++seed) {
    if (!dark[seed] || component[seed] >= 0) continue;
    // One 4-connected dark region, flood-filled.
    pixels.clear();
    stack.assign(1, seed);
    component[seed] = label;
    int bx0 = w, bx1 = -1, by0 = h, by1 = -1;
    while (!stack.empty()) {
      const size_t p = stack.back();
      stack.pop_back();
      pixels.push_back(p);
      const int x = static_cast<int>(p % w), y = static_cast<int>(p / w);
      bx0 = std::min(bx0, x), bx1 = std::max(bx1, x), by0 = std::min(by0, y), by1 = std::max(by1, y);
      const int nx[4] = {x + 1, x - 1, x, x}, ny[4] = {y, y, y + 1, y - 1};
      for (int k = 0; k < 4; ++k) {
        if (nx[k] < 0 || ny[k] < 0 || nx[k] >= w || ny[k] >= h) continue;
        const size_t q = static_cast<size_t>(ny[k]) * w + nx[k];
        if (dark[q] && component[q] < 0) {
          component[q] = label;
          stack.push_back(q);
        }
      }
    }
    const int this_label = label++;
    const int size = static_cast<int>(pixels.size());
    const double box = static_cast<double>(bx1 - bx0 + 1) * (by1 - by0 + 1);
    if (size < o.min_pixels || size > o.max_pixels || size < o.min_fill * box) continue;
    // The ring: pixels at Chebyshev distance 2–3 from the region (the reveals and the wall beside it).
    int ring = 0, ring_sun = 0;
    values.clear();
    std::vector<float> ring_shadow_v;  // v of the ring's sun-facing pixels in shadow (the rim rule)
    for (int y = std::max(0, by0 - 3); y <= std::min(h - 1, by1 + 3); ++y)
      for (int x = std::max(0, bx0 - 3); x <= std::min(w - 1, bx1 + 3); ++x) {
        const size_t p = static_cast<size_t>(y) * w + x;
        if (component[p] == this_label) continue;
        int nearest = 4;
        for (int dy = -3; dy <= 3 && nearest > 1; ++dy)
          for (int dx = -3; dx <= 3; ++dx) {
            const int qx = x + dx, qy = y + dy;
            if (qx < 0 || qy < 0 || qx >= w || qy >= h) continue;
            if (component[static_cast<size_t>(qy) * w + qx] == this_label)
              nearest = std::min(nearest, std::max(std::abs(dx), std::abs(dy)));
          }
        if (nearest < 2 || nearest > 3) continue;
        ++ring;
        if (sun[p]) {
          ++ring_sun;
          values.push_back(rlum[p]);
          if (l.visibility.values()[p] < 0.5f) ring_shadow_v.push_back(l.visibility.values()[p]);
        }
      }
    const bool rim_in_shadow = o.inherit_ring_shadow && ring_sun >= o.min_pixels &&
                               static_cast<double>(ring_shadow_v.size()) >= o.min_ring_shadow * ring_sun;
    if (ring_sun == 0 || (!rim_in_shadow && ring_sun < o.min_ring_sun_facing * ring)) continue;
    const float ring_r = Median(&values);
    values.clear();
    for (size_t p : pixels) values.push_back(rlum[p]);
    if (!(ring_r * o.darkness_ratio >= Median(&values))) continue;
    ++out.windows;

    if (rim_in_shadow) {
      // The rim rule: the opening is inside the rim's cast shadow; its lit-called pixels take the
      // rim's shadowed v (the matte's own value there, 0 in the umbra).
      const float rim_v = Median(&ring_shadow_v);
      ++out.inherited;
      for (size_t p : pixels) {
        if (l.visibility.values()[p] < 0.5f) continue;
        decisions.push_back({p, rim_v});
        ++out.to_shadow;
      }
      continue;
    }

    // The lit level: the brighter half of the labelled-lit pixels, per channel; the sun share there.
    std::vector<size_t> lit;
    for (size_t p : pixels)
      if (l.visibility.values()[p] >= 0.5f) lit.push_back(p);
    if (lit.size() < std::max<double>(o.min_pixels, o.min_lit_fraction * size)) continue;
    values.clear();
    for (size_t p : lit) values.push_back(rgb.values()[p * 3] + rgb.values()[p * 3 + 1] + rgb.values()[p * 3 + 2]);
    const float mid = Median(&values);
    Eigen::Vector3f level, share;
    bool usable = true;
    for (int c = 0; c < 3 && usable; ++c) {
      values.clear();
      for (size_t p : lit)
        if (rgb.values()[p * 3] + rgb.values()[p * 3 + 1] + rgb.values()[p * 3 + 2] >= mid)
          values.push_back(rgb.values()[p * 3 + c]);
      level[c] = Median(&values);
      values.clear();
      for (size_t p : lit) {
        const size_t i = p * 3 + c;
        const float sun_c = l.sun_shading.values()[i];
        const float total = sun_c + l.sky_shading.values()[i] + l.indirect_shading.values()[i];
        values.push_back(total > o.min_reference ? std::max(0.0f, sun_c) / total : 0.0f);
      }
      share[c] = Median(&values);
      usable = level[c] > o.min_reference && share[c] > o.min_sun_share;
    }
    if (!usable) continue;
    ++out.used;

    // Per pixel: v̂ from I / L = 1 − (1 − v)·s, least squares over the channels.
    const float share_norm = std::max(share.squaredNorm(), 1e-12f);
    for (size_t p : pixels) {
      Eigen::Vector3f loss;
      for (int c = 0; c < 3; ++c) loss[c] = 1.0f - rgb.values()[p * 3 + c] / level[c];
      const float fitted = std::clamp(1.0f - loss.dot(share) / share_norm, 0.0f, 1.0f);
      const bool was_lit = l.visibility.values()[p] >= 0.5f, now_lit = fitted >= 0.5f;
      if (was_lit == now_lit) continue;
      decisions.push_back({p, fitted});
      ++(now_lit ? out.to_light : out.to_shadow);
    }
  }

  for (const Decision& d : decisions) {
    l.visibility.values()[d.pixel] = d.visibility;
    l.shadow_label.values()[d.pixel] = d.visibility >= 0.5f ? 1.0f : 0.0f;
    for (int c = 0; c < 3; ++c) {
      // R = I / S_tot as DivideReflectance: guarded, clamped.
      const size_t i = d.pixel * 3 + c;
      const float total = d.visibility * l.sun_shading.values()[i] + l.sky_shading.values()[i] + l.indirect_shading.values()[i];
      const float r = total > o.min_reference ? rgb.values()[i] / total : 0.0f;
      l.reflectance.values()[i] = std::isfinite(r) ? std::clamp(r, 0.0f, kMaxReflectance) : 0.0f;
    }
  }
  out.message = Format("window shadows: ", out.windows, " dark compact regions in sun-facing walls, ", out.used,
                       " with a lit level",
                       o.inherit_ring_shadow ? Format(", ", out.inherited, " in their rim's cast shadow") : std::string(), "; ",
                       out.to_shadow, " px to shadow, ", out.to_light, " px to light");
  return out;
}

}  // namespace sunshift
