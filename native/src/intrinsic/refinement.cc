#include "intrinsic/refinement.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <deque>

#include "core/error.h"

namespace sunshift {

RefinementResult RefineLayers(const Image& radiance, const Mask& covered, IntrinsicLayers* layers,
                              const RefinementOptions& o) {
  if (o.walk_px < 1 || o.boundary_step < 1 || !(o.max_reflectance_distance > 0) || !(o.max_ratio_error > 1) ||
      !(o.min_intensity_gap >= 0) || o.shadow_resolve_px < 0 || !(o.shadow_resolve_chroma > 0) ||
      !(o.shadow_resolve_max_visibility >= 0 && o.shadow_resolve_max_visibility < 0.5f) ||
      !(o.penumbra_sun_share_power >= 0 && std::isfinite(o.penumbra_sun_share_power)))
    throw Error("stage 7 options: walk_px >= 1, boundary_step >= 1, max_reflectance_distance > 0, "
                "max_ratio_error > 1, min_intensity_gap >= 0, shadow_resolve_px >= 0, shadow_resolve_chroma > 0, "
                "0 <= shadow_resolve_max_visibility < 0.5, finite penumbra_sun_share_power >= 0 expected");
  const int w = radiance.width(), h = radiance.height();
  IntrinsicLayers& l = *layers;
  RefinementResult out;
  const Image& v = l.visibility;
  auto inside = [&](int x, int y) { return x >= 0 && y >= 0 && x < w && y < h && covered.at(x, y); };
  auto sunward = [&](int x, int y) { return l.sun_shading.at(x, y, 0) + l.sun_shading.at(x, y, 1) + l.sun_shading.at(x, y, 2) > 0; };
  auto env = [&](int x, int y, int c) { return l.sky_shading.at(x, y, c) + l.indirect_shading.at(x, y, c); };

  // Pairs: from every boundary_step-th pixel with a lit/shadow transition in its 4-neighbourhood,
  // walk along the visibility gradient to a lit pixel and against it to a shadowed one.
  Image offset_sum(w, h, 3, 0.0f);
  std::vector<int> hits(static_cast<size_t>(w) * h, 0);
  struct Pair { int sx, sy, lx, ly; };
  std::vector<Pair> pairs;
  int seed = 0;
  for (int y = 1; y + 1 < h; ++y)
    for (int x = 1; x + 1 < w; ++x) {
      if (!inside(x, y) || !sunward(x, y)) continue;
      const bool shadow = v.at(x, y) < 0.5f;
      bool boundary = false;
      for (auto [dx, dy] : {std::pair{1, 0}, {-1, 0}, {0, 1}, {0, -1}})
        boundary |= inside(x + dx, y + dy) && (v.at(x + dx, y + dy) < 0.5f) != shadow;
      if (!boundary || seed++ % o.boundary_step) continue;
      // Sobel gradient of v: points towards the light.
      float gx = 0, gy = 0;
      for (int j = -1; j <= 1; ++j)
        for (int i = -1; i <= 1; ++i) {
          if (!inside(x + i, y + j)) continue;
          const float weight = (i == 0 || j == 0) ? 2.0f : 1.0f;
          gx += i * weight * v.at(x + i, y + j);
          gy += j * weight * v.at(x + i, y + j);
        }
      const float norm = std::hypot(gx, gy);
      if (!(norm > 1e-6f)) continue;
      gx /= norm;
      gy /= norm;
      auto walk = [&](float sign, bool want_lit, int* px, int* py) {
        for (int t = 1; t <= o.walk_px; ++t) {
          const int qx = static_cast<int>(std::lround(x + sign * t * gx)), qy = static_cast<int>(std::lround(y + sign * t * gy));
          if (!inside(qx, qy) || !sunward(qx, qy)) return false;
          const float q = v.at(qx, qy);
          if (want_lit ? q >= o.lit_threshold : q <= o.shadow_threshold) {
            *px = qx;
            *py = qy;
            return true;
          }
        }
        return false;
      };
      Pair p;
      if (!walk(1.0f, true, &p.lx, &p.ly) || !walk(-1.0f, false, &p.sx, &p.sy)) continue;
      // Same reflectance (small D of eq. 3.6), chromatic alignment, a usable intensity gap.
      float distance = 0;
      bool ok = true;
      Eigen::Vector3f x_sl;
      for (int c = 0; c < 3 && ok; ++c) {
        const float rl = l.reflectance.at(p.lx, p.ly, c), rs = l.reflectance.at(p.sx, p.sy, c);
        distance += std::abs(std::log(rl + 1e-3f) - std::log(rs + 1e-3f));
        const float il = radiance.at(p.lx, p.ly, c), is = radiance.at(p.sx, p.sy, c);
        const float al = v.at(p.lx, p.ly) * l.sun_shading.at(p.lx, p.ly, c) + env(p.lx, p.ly, c);
        const float as = v.at(p.sx, p.sy) * l.sun_shading.at(p.sx, p.sy, c) + env(p.sx, p.sy, c);
        if (!(il > 0 && is > 0 && al > 0 && as > 0) || !(il - is > o.min_intensity_gap * il)) {
          ok = false;
          break;
        }
        const float ratio_error = std::abs(std::log((il / is) / (al / as)));
        if (!(ratio_error < std::log(o.max_ratio_error))) ok = false;
        x_sl[c] = (is * al - il * as) / (il - is);  // DESIGN.md's corrected eq. 3.19
        if (!std::isfinite(x_sl[c])) ok = false;
      }
      if (!ok || !(distance < o.max_reflectance_distance)) {
        ++out.rejected;
        continue;
      }
      pairs.push_back(p);
      for (auto [qx, qy] : {std::pair{p.lx, p.ly}, {p.sx, p.sy}}) {
        for (int c = 0; c < 3; ++c) offset_sum.at(qx, qy, c) += x_sl[c];
        ++hits[static_cast<size_t>(qy) * w + qx];
      }
    }
  out.pairs = static_cast<int>(pairs.size());
  if (pairs.empty()) {
    out.message = Format("no lit/shadow pair passed (", out.rejected, " rejected): layers unchanged");
    return out;
  }

  // S_env^n by the screened least squares of §3.5.2, then split back over sky and indirect.
  Image env_shading(w, h, 3, 0.0f);
  Mask constrained(w, h, 1, 0);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      if (!covered.at(x, y)) continue;
      for (int c = 0; c < 3; ++c) env_shading.at(x, y, c) = std::max(0.0f, env(x, y, c));
      const int n = hits[static_cast<size_t>(y) * w + x];
      if (n == 0) continue;
      constrained.at(x, y) = 1;
      for (int c = 0; c < 3; ++c) offset_sum.at(x, y, c) /= static_cast<float>(n);
    }
  out.env = RefineEnvShading(env_shading, covered, offset_sum, constrained, o.env);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      for (int c = 0; c < 3 && covered.at(x, y); ++c) {
        const float before = env_shading.at(x, y, c), after = std::max(0.0f, out.env.env_shading.at(x, y, c));
        if (before > 1e-6f) {
          const float scale = after / before;
          l.sky_shading.at(x, y, c) *= scale;
          l.indirect_shading.at(x, y, c) *= scale;
        } else {
          l.sky_shading.at(x, y, c) = after;  // no split to keep: all to the sky
          l.indirect_shading.at(x, y, c) = 0.0f;
        }
      }

  // Penumbra: v from the reflectance of the closest pair's lit pixel (multi-source BFS over the
  // proxy pixels), blended with the stage-6 matte by the pixel's sun share (penumbra_sun_share_power).
  if (o.resolve_penumbra) {
    // Each pair's R first: its lit pixel may itself lie in 0 < v < 1 and be re-solved below.
    std::vector<Eigen::Vector3f> pair_reflectance(pairs.size());
    for (size_t k = 0; k < pairs.size(); ++k)
      for (int c = 0; c < 3; ++c) {
        const Pair& p = pairs[k];
        const float al = v.at(p.lx, p.ly) * l.sun_shading.at(p.lx, p.ly, c) + env(p.lx, p.ly, c);
        pair_reflectance[k][c] = al > 1e-6f ? radiance.at(p.lx, p.ly, c) / al : 0.0f;
      }
    std::vector<int> nearest(static_cast<size_t>(w) * h, -1), steps(static_cast<size_t>(w) * h, 0);
    std::deque<int> queue;
    for (size_t k = 0; k < pairs.size(); ++k)
      for (auto [qx, qy] : {std::pair{pairs[k].lx, pairs[k].ly}, {pairs[k].sx, pairs[k].sy}}) {
        const int i = qy * w + qx;
        if (nearest[i] < 0) {
          nearest[i] = static_cast<int>(k);
          queue.push_back(i);
        }
      }
    while (!queue.empty()) {
      const int i = queue.front();
      queue.pop_front();
      const int x = i % w, y = i / w;
      for (auto [dx, dy] : {std::pair{1, 0}, {-1, 0}, {0, 1}, {0, -1}}) {
        const int qx = x + dx, qy = y + dy;
        if (!inside(qx, qy) || nearest[qy * w + qx] >= 0) continue;
        nearest[qy * w + qx] = nearest[i];
        steps[qy * w + qx] = steps[i] + 1;
        queue.push_back(qy * w + qx);
      }
    }
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) {
        const float vp = v.at(x, y);
        if (!inside(x, y) || !sunward(x, y) || nearest[y * w + x] < 0) continue;
        // Labelled shadow (v = 0) near a pair: the light the 2-px matte band missed (a penumbra
        // wider than the band) makes R = I / S_env too bright right where a new sun reveals it.
        const bool labelled_shadow = vp <= 0.0f && o.shadow_resolve_px > 0 && steps[y * w + x] <= o.shadow_resolve_px;
        if (!(vp > 0.0f && vp < 1.0f) && !labelled_shadow) continue;
        const Eigen::Vector3f& r = pair_reflectance[static_cast<size_t>(nearest[y * w + x])];
        double num = 0, den = 0, sun_sum = 0, total_sum = 0;
        std::array<double, 3> channel_v{};
        int channels = 0;
        for (int c = 0; c < 3; ++c) {
          // The v that gives the pixel the pair's R with the refined shading.
          const float sun = l.sun_shading.at(x, y, c);
          sun_sum += sun;
          total_sum += sun + std::max(0.0f, env(x, y, c));
          if (!(r[c] > 1e-4f) || !(sun > 1e-4f)) continue;
          num += sun * (radiance.at(x, y, c) / r[c] - env(x, y, c));  // least squares over channels
          den += static_cast<double>(sun) * sun;
          channel_v[channels++] = (radiance.at(x, y, c) / r[c] - env(x, y, c)) / sun;
        }
        if (!(den > 0) || !(total_sum > 0)) continue;
        const double fit = num / den;
        if (labelled_shadow) {
          // Sunlight has the sun's colour: every channel must ask for the same v. An excess of
          // another colour (I / R − S_env ∝ S_env when the albedo differs from the pair's) is kept.
          double spread = 0;
          for (int k = 0; k < channels; ++k) spread = std::max(spread, std::abs(channel_v[k] - fit));
          if (!(fit > 0) || spread > o.shadow_resolve_chroma * fit) continue;
          l.visibility.at(x, y) = static_cast<float>(std::min(fit, double(o.shadow_resolve_max_visibility)));
          if (out.shadow_fit.empty()) out.shadow_fit.Resize(w, h, 1, -1.0f);
          out.shadow_fit.at(x, y) = static_cast<float>(std::min(fit, 1.0));
          ++out.shadow_pixels_resolved;
          continue;
        }
        const double resolved = std::clamp(fit, 0.0, 1.0);
        const double weight = std::pow(std::clamp(sun_sum / total_sum, 0.0, 1.0), o.penumbra_sun_share_power);
        l.visibility.at(x, y) = static_cast<float>(std::clamp(weight * resolved + (1.0 - weight) * vp, 0.0, 1.0));
        ++out.penumbra_pixels;
      }
  }
  DivideReflectance(radiance, l, &l.reflectance);
  out.message = Format(out.pairs, " pairs (", out.rejected, " rejected); ", out.env.message, "; ", out.penumbra_pixels,
                       " penumbra px re-solved, ", out.shadow_pixels_resolved, " labelled-shadow px given sunlight");
  return out;
}

}  // namespace sunshift
