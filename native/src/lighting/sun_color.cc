#include "lighting/sun_color.h"

#include <algorithm>
#include <cmath>
#include <optional>

#include "core/error.h"

namespace sunshift {
namespace {

constexpr double kPi = 3.14159265358979323846;

float Luminance(const float* rgb) { return 0.2126f * rgb[0] + 0.7152f * rgb[1] + 0.0722f * rgb[2]; }

Eigen::Vector2f Chroma(const float* rgb) {
  const float sum = rgb[0] + rgb[1] + rgb[2];
  if (!(sum > 1e-8f)) return Eigen::Vector2f(1.0f / 3, 1.0f / 3);
  return Eigen::Vector2f(rgb[0] / sum, rgb[1] / sum);
}

double Median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  const size_t mid = v.size() / 2;
  std::nth_element(v.begin(), v.begin() + mid, v.end());
  double m = v[mid];
  if (v.size() % 2 == 0) m = 0.5 * (m + *std::max_element(v.begin(), v.begin() + mid));
  return m;
}

}  // namespace

std::vector<int> KMeans1D(const std::vector<float>& values, int clusters, int max_iterations, double tolerance,
                          std::vector<double>* centres, KMeansReport* report) {
  if (clusters < 1) throw Error("K-means needs at least one cluster");
  if (max_iterations < 1) throw Error(Format("K-means needs max_iterations >= 1, got ", max_iterations));
  if (!(tolerance > 0.0 && std::isfinite(tolerance)))
    throw Error(Format("K-means needs a positive finite tolerance, got ", tolerance));
  std::vector<int> label(values.size(), 0);
  centres->assign(static_cast<size_t>(clusters), 0.0);
  KMeansReport result;
  result.values = values.size();
  if (values.empty()) {
    result.converged = true;  // nothing to cluster
    if (report) *report = result;
    return label;
  }
  std::vector<float> sorted = values;
  std::sort(sorted.begin(), sorted.end());
  for (int k = 0; k < clusters; ++k)
    (*centres)[k] = sorted[std::min(sorted.size() - 1, static_cast<size_t>((k + 0.5) / clusters * sorted.size()))];
  int it = 0;
  double moved = 0.0;
  for (; it < max_iterations; ++it) {
    std::vector<double> sum(static_cast<size_t>(clusters), 0.0);
    std::vector<size_t> count(static_cast<size_t>(clusters), 0);
    for (size_t i = 0; i < values.size(); ++i) {
      int best = 0;
      for (int k = 1; k < clusters; ++k)
        if (std::abs(values[i] - (*centres)[k]) < std::abs(values[i] - (*centres)[best])) best = k;
      label[i] = best;
      sum[best] += values[i];
      ++count[best];
    }
    moved = 0.0;
    for (int k = 0; k < clusters; ++k) {
      if (count[k] == 0) continue;  // empty cluster keeps its centre
      const double next = sum[k] / count[k];
      moved = std::max(moved, std::abs(next - (*centres)[k]));
      (*centres)[k] = next;
    }
    if (moved < tolerance) {
      ++it;
      result.converged = true;
      break;
    }
  }
  double squares = 0.0;
  for (size_t i = 0; i < values.size(); ++i) {
    const double d = values[i] - (*centres)[static_cast<size_t>(label[i])];
    squares += d * d;
  }
  result.iterations = it;
  result.last_move = moved;
  result.rms_residual = std::sqrt(squares / static_cast<double>(values.size()));  // values not empty
  if (report) *report = result;
  return label;
}

namespace {

// Confident shadow / light of one view (thesis §3.3): K-means on luminance, a cluster is "shadow"
// if its lit/shadow ratio under ṽ is below the mean ratio of the K clusters; intersected with ṽ.
void ConfidentMasks(const SunColorView& view, const SunColorOptions& options, Mask* shadow, Mask* lit_mask,
                    size_t* shadow_count, KMeansReport* kmeans) {
  const Image& image = *view.radiance;
  const PixelLighting& light = *view.lighting;
  const int w = image.width(), h = image.height();
  std::vector<float> luminance;
  std::vector<int> pixel;
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      if (light.covered.at(x, y) && view.valid->at(x, y)) {
        luminance.push_back(Luminance(image.pixel(x, y)));
        pixel.push_back(y * w + x);
      }
  std::vector<double> centres;
  const std::vector<int> label =
      KMeans1D(luminance, options.clusters, options.kmeans_max_iterations, options.kmeans_tolerance, &centres, kmeans);
  std::vector<double> lit(static_cast<size_t>(options.clusters), 0.0), dark(static_cast<size_t>(options.clusters), 0.0);
  for (size_t i = 0; i < pixel.size(); ++i) {
    const bool proxy_lit = light.visibility.values()[static_cast<size_t>(pixel[i])] > 0.5f;
    (proxy_lit ? lit : dark)[static_cast<size_t>(label[i])] += 1.0;
  }
  std::vector<double> ratio(static_cast<size_t>(options.clusters), 0.0);
  double mean_ratio = 0.0;
  int populated = 0;
  for (int k = 0; k < options.clusters; ++k) {
    if (lit[k] + dark[k] == 0) continue;
    ratio[k] = lit[k] / (dark[k] + 1.0);  // +1: a cluster with no proxy shadow is "all lit"
    mean_ratio += ratio[k];
    ++populated;
  }
  mean_ratio /= std::max(1, populated);
  shadow->Resize(w, h, 1, 0);
  lit_mask->Resize(w, h, 1, 0);
  *shadow_count = 0;
  for (size_t i = 0; i < pixel.size(); ++i) {
    const bool cluster_shadow = ratio[static_cast<size_t>(label[i])] < mean_ratio;
    const bool proxy_lit = light.visibility.values()[static_cast<size_t>(pixel[i])] > 0.5f;
    if (cluster_shadow && !proxy_lit) {
      shadow->values()[static_cast<size_t>(pixel[i])] = 1;
      ++*shadow_count;
    }
    if (!cluster_shadow && proxy_lit) lit_mask->values()[static_cast<size_t>(pixel[i])] = 1;
  }
}

// Reflectance chromaticity implied by a colour under a shading: chroma(I / S).
Eigen::Vector2f ReflectanceChroma(const float* radiance, const Eigen::Vector3d& shading) {
  float r[3];
  for (int c = 0; c < 3; ++c) r[c] = shading[c] > 1e-9 ? static_cast<float>(radiance[c] / shading[c]) : 0.0f;
  return Chroma(r);
}

// Lit/shadow pairs of one view and their eq. 3.5 estimates. "Similar chrominance" compares the
// reflectance chromaticities the pair implies: I_s / E_s against I_l / (E_l + L_guess · c_l).
// Raw chromaticities would not do: shadows are lit by the blue sky alone, so the same material is
// bluer there. Without a guess (first pass) chrominance is not constrained.
size_t FindPairs(const SunColorView& view, const Mask& shadow, const Mask& lit_mask, const SunColorOptions& options,
                 const Eigen::Vector3d* guess, std::vector<double> samples[3]) {
  const Image& image = *view.radiance;
  const PixelLighting& light = *view.lighting;
  const ViewMaps& maps = *view.maps;
  const int w = image.width(), h = image.height();
  const double normal_jump_cos = std::cos(options.normal_jump_deg * kPi / 180.0);
  auto usable = [&](int x, int y) {
    return x >= 0 && y >= 0 && x < w && y < h && light.covered.at(x, y) && view.valid->at(x, y);
  };
  auto env = [&](int index) {
    Eigen::Vector3d e;
    for (int c = 0; c < 3; ++c)
      e[c] = light.sky_shading.values()[static_cast<size_t>(index) * 3 + c] +
             light.indirect_shading.values()[static_cast<size_t>(index) * 3 + c];
    return e;
  };
  size_t pairs = 0;
  const int step = std::max(1, options.boundary_step_px);
  std::vector<uint8_t> cell_used(static_cast<size_t>((w / step + 1) * (h / step + 1)), 0);
  for (int y = 1; y + 1 < h; ++y)
    for (int x = 1; x + 1 < w; ++x) {
      if (!shadow.at(x, y)) continue;
      if (shadow.at(x - 1, y) && shadow.at(x + 1, y) && shadow.at(x, y - 1) && shadow.at(x, y + 1)) continue;
      uint8_t& used = cell_used[static_cast<size_t>((y / step) * (w / step + 1) + x / step)];
      if (used) continue;
      used = 1;
      // Direction into the shadow: gradient of the shadow mask over a 5x5 window.
      Eigen::Vector2f g = Eigen::Vector2f::Zero();
      for (int dy = -2; dy <= 2; ++dy)
        for (int dx = -2; dx <= 2; ++dx) {
          const int xx = std::clamp(x + dx, 0, w - 1), yy = std::clamp(y + dy, 0, h - 1);
          g += static_cast<float>(shadow.at(xx, yy)) * Eigen::Vector2f(static_cast<float>(dx), static_cast<float>(dy));
        }
      if (g.norm() < 1e-6f) continue;
      g.normalize();
      // Candidates along one side, up to the first depth or normal discontinuity of the proxy.
      // (The thesis rejects the whole sample there; stopping the walk keeps the pixels before it.)
      auto walk = [&](float sign, const Mask& side) {
        std::vector<int> found;
        int px = x, py = y;
        for (int k = 1; k <= options.max_walk_px; ++k) {
          const int qx = static_cast<int>(std::lround(x + sign * k * g.x()));
          const int qy = static_cast<int>(std::lround(y + sign * k * g.y()));
          if (qx == px && qy == py) continue;
          if (!usable(qx, qy)) break;
          const float z0 = maps.depth_m.at(px, py), z1 = maps.depth_m.at(qx, qy);
          if (std::abs(z1 - z0) > options.depth_jump * std::min(z0, z1)) break;
          const Eigen::Map<const Eigen::Vector3f> n0(light.normal_world.pixel(px, py)), n1(light.normal_world.pixel(qx, qy));
          if (n0.dot(n1) < normal_jump_cos) break;
          px = qx;
          py = qy;
          if (k > options.penumbra_skip_px && side.at(qx, qy)) found.push_back(qy * w + qx);
        }
        return found;
      };
      const std::vector<int> lit_side = walk(-1.0f, lit_mask);
      const std::vector<int> shadow_side = walk(1.0f, shadow);
      if (lit_side.empty() || shadow_side.empty()) continue;
      // The lit point: the brightest lit candidate (thesis §3.3), or the median one (see
      // SunColorOptions::pair_choice).
      const float* pixels = image.values().data();
      auto pick = [&](std::vector<int> candidates, bool brightest) {
        if (candidates.empty()) return -1;
        std::sort(candidates.begin(), candidates.end(), [&](int a, int b) {
          const float la = Luminance(pixels + 3 * a), lb = Luminance(pixels + 3 * b);
          return la != lb ? la < lb : a < b;  // ties by index: deterministic
        });
        if (options.pair_choice == SunColorOptions::PairChoice::kMedian) return candidates[candidates.size() / 2];
        return brightest ? candidates.back() : candidates.front();
      };
      const int lit_index = pick(lit_side, true);
      const double cl = light.sun_cosine.values()[static_cast<size_t>(lit_index)];
      if (cl < options.min_sun_cosine) continue;
      const float* il = pixels + 3 * lit_index;
      const Eigen::Vector3d el = env(lit_index);
      // The shadow point: the darkest (or median) shadow candidate of similar reflectance chrominance.
      std::vector<int> similar;
      for (int i : shadow_side)
        if (!guess || (ReflectanceChroma(pixels + 3 * i, env(i)) - ReflectanceChroma(il, el + cl * *guess)).norm() <=
                          options.max_chroma_distance)
          similar.push_back(i);
      const int shadow_index = pick(similar, false);
      if (shadow_index < 0) continue;
      // Eq. 3.5 with v_l = 1, v_s = 0 (DESIGN.md's corrected form): L = (I_l·E_s − I_s·E_l) / (I_s·c_l).
      const float* is = image.values().data() + 3 * shadow_index;
      const Eigen::Vector3d es = env(shadow_index);
      Eigen::Vector3d l;
      bool good = true;
      for (int c = 0; c < 3 && good; ++c) {
        const double denominator = is[c] * cl;
        const double numerator = il[c] * es[c] - is[c] * el[c];
        good = std::abs(denominator) > options.min_denominator &&
               numerator >= options.min_relative_contrast * il[c] * es[c];
        if (good) l[c] = numerator / denominator;
        good = good && l[c] > 0.0 && std::isfinite(l[c]);
      }
      if (!good) continue;
      for (int c = 0; c < 3; ++c) samples[c].push_back(l[c]);
      ++pairs;
    }
  return pairs;
}

}  // namespace

SunColorEstimate EstimateSunColor(const std::vector<SunColorView>& views, const SunColorOptions& options,
                                  std::vector<Mask>* confident_shadow_out) {
  SunColorEstimate estimate;
  std::vector<Mask> shadows(views.size()), lits(views.size());
  for (size_t k = 0; k < views.size(); ++k) {
    size_t count = 0;
    KMeansReport kmeans;
    ConfidentMasks(views[k], options, &shadows[k], &lits[k], &count, &kmeans);
    estimate.confident_shadow_pixels.push_back(count);
    estimate.kmeans_per_view.push_back(kmeans);
  }
  // Pass 0 pairs without a chrominance test; each later pass tests chrominance under the
  // previous pass's median L_sun (fixed number of passes: the median settles in one or two).
  std::optional<Eigen::Vector3d> guess;
  for (int pass = 0; pass <= options.chroma_passes; ++pass) {
    std::vector<double> samples[3];
    std::vector<size_t> per_view;
    for (size_t k = 0; k < views.size(); ++k)
      per_view.push_back(FindPairs(views[k], shadows[k], lits[k], options, guess ? &*guess : nullptr, samples));
    if (samples[0].empty()) {
      if (pass == 0) break;
      continue;  // keep the previous pass's estimate
    }
    estimate.pairs_per_view = per_view;
    estimate.pairs = samples[0].size();
    for (int c = 0; c < 3; ++c) {
      estimate.color[c] = Median(samples[c]);
      std::vector<double> deviation(samples[c].size());
      for (size_t i = 0; i < deviation.size(); ++i) deviation[i] = std::abs(samples[c][i] - estimate.color[c]);
      estimate.spread[c] = estimate.color[c] > 0 ? Median(deviation) / estimate.color[c] : 0.0;
    }
    estimate.passes = pass + 1;
    guess = estimate.color;
  }
  if (confident_shadow_out) *confident_shadow_out = std::move(shadows);
  if (estimate.pairs == 0) {
    estimate.message = "no lit/shadow pairs were found across any confident shadow boundary";
    return estimate;
  }
  estimate.ok = estimate.pairs >= options.min_pairs;
  estimate.message = estimate.ok ? Format(estimate.pairs, " pairs") :
      Format("only ", estimate.pairs, " lit/shadow pairs (need ", options.min_pairs, "): the sun colour is uncertain");
  return estimate;
}

}  // namespace sunshift
