#include "intrinsic/pixel_refine.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include <Eigen/Core>

#include "core/error.h"
#include "core/median.h"
#include "intrinsic/labelling.h"

namespace sunshift {

PixelRefineResult RefinePixelLabels(const Image& rgb, const Segmentation& segmentation, const Image& segment_labels,
                                    const Image& env_shading, const Image& sun_shading,
                                    const PixelRefineOptions& options) {
  if (options.reference_radius_px < 0 || !(options.evidence_cap > 0) || !(options.evidence_weight >= 0) ||
      !(options.segment_weight >= 0) || !(options.smoothness >= 0) || !(options.contrast_sigma > 0) ||
      !(options.log_epsilon > 0))
    throw Error(Format("pixel refinement: reference_radius_px >= 0, evidence_cap > 0, contrast_sigma > 0, log_epsilon > 0 "
                       "and non-negative weights expected, got radius ", options.reference_radius_px, ", cap ",
                       options.evidence_cap, ", sigma ", options.contrast_sigma));
  const ImageI& segments = segmentation.labels;
  const int w = rgb.width(), h = rgb.height();
  if (rgb.channels() != 3 || env_shading.channels() != 3 || sun_shading.channels() != 3 ||
      segment_labels.channels() != 1 || !segments.SameSize(rgb) || !segment_labels.SameSize(rgb) ||
      !env_shading.SameSize(rgb) || !sun_shading.SameSize(rgb))
    throw InternalError("RefinePixelLabels: image, segments, labels and shadings must share one size");

  PixelRefineResult out;
  out.pixel_labels = segment_labels;
  const size_t n = rgb.pixel_count();
  const float eps = options.log_epsilon;

  // Nodes: labelled pixels with finite candidates. ln R_0, ln R_1 and ln I per node.
  std::vector<int> node(n, -1);
  std::vector<Eigen::Vector3f> log_r0, log_r1, log_i;
  std::vector<int> node_pixel;
  for (size_t p = 0; p < n; ++p) {
    const int s = segments.data()[p];
    const float label = segment_labels.values()[p];
    if (s < 0 || s >= segmentation.count || (label != 0.0f && label != 1.0f)) continue;
    Eigen::Vector3f a, b, i;
    bool ok = true;
    for (int c = 0; c < 3; ++c) {
      const float image = rgb.values()[p * 3 + c], env = env_shading.values()[p * 3 + c],
                  sun = sun_shading.values()[p * 3 + c];
      if (!std::isfinite(image) || !std::isfinite(sun) || !(env > 1e-6f) || !std::isfinite(env)) ok = false;
      if (!ok) break;
      a[c] = std::log(std::max(0.0f, image / env) + eps);           // R(0) = I / S_env
      b[c] = std::log(std::max(0.0f, image / (env + std::max(0.0f, sun))) + eps);  // R(1) = I / (S_sun + S_env)
      i[c] = std::log(std::max(0.0f, image) + eps);
    }
    if (!ok) continue;
    node[p] = static_cast<int>(node_pixel.size());
    node_pixel.push_back(static_cast<int>(p));
    log_r0.push_back(a);
    log_r1.push_back(b);
    log_i.push_back(i);
  }
  out.nodes = static_cast<int>(node_pixel.size());
  if (node_pixel.empty()) {
    out.message = "pixel refinement: no labelled pixel with finite candidates; labels kept";
    return out;
  }

  // R̂_t: per-channel median of ln R_{y_t} over the segment's nodes (the median of the log is the
  // log of the median).
  const int count = segmentation.count;
  std::vector<std::vector<float>> values(static_cast<size_t>(count) * 3);
  for (size_t k = 0; k < node_pixel.size(); ++k) {
    const size_t p = static_cast<size_t>(node_pixel[k]);
    const int s = segments.data()[p];
    const Eigen::Vector3f& r = segment_labels.values()[p] == 0.0f ? log_r0[k] : log_r1[k];
    for (int c = 0; c < 3; ++c) values[static_cast<size_t>(s) * 3 + c].push_back(r[c]);
  }
  std::vector<Eigen::Vector3f> reference(count, Eigen::Vector3f::Zero());
  std::vector<uint8_t> has_reference(count, 0);
  for (int s = 0; s < count; ++s) {
    if (values[static_cast<size_t>(s) * 3].empty()) continue;
    for (int c = 0; c < 3; ++c) reference[s][c] = Median(&values[static_cast<size_t>(s) * 3 + c]);
    has_reference[s] = 1;
  }

  // Unary: evidence from the nearby segments' reflectances plus the segment prior.
  BinaryEnergy energy;
  energy.unary.resize(node_pixel.size());
  const int r = options.reference_radius_px;
  std::vector<int> nearby;
  for (size_t k = 0; k < node_pixel.size(); ++k) {
    const int p = node_pixel[k], px = p % w, py = p / w;
    nearby.clear();
    for (int y = std::max(0, py - r); y <= std::min(h - 1, py + r); ++y)
      for (int x = std::max(0, px - r); x <= std::min(w - 1, px + r); ++x) {
        const int t = segments.at(x, y);
        if (t < 0 || t >= count || !has_reference[t]) continue;
        if (std::find(nearby.begin(), nearby.end(), t) == nearby.end()) nearby.push_back(t);
      }
    double h0 = options.evidence_cap, h1 = options.evidence_cap;
    for (int t : nearby) {
      h0 = std::min(h0, static_cast<double>((log_r0[k] - reference[t]).cwiseAbs().sum()));
      h1 = std::min(h1, static_cast<double>((log_r1[k] - reference[t]).cwiseAbs().sum()));
    }
    const bool shadow = segment_labels.values()[static_cast<size_t>(p)] == 0.0f;
    energy.unary[k][0] = options.evidence_weight * h0 / options.evidence_cap + (shadow ? 0.0 : options.segment_weight);
    energy.unary[k][1] = options.evidence_weight * h1 / options.evidence_cap + (shadow ? options.segment_weight : 0.0);
  }

  // Pairwise: contrast-sensitive Potts between 4-neighbour nodes.
  const double inv_two_sigma2 = 1.0 / (2.0 * options.contrast_sigma * options.contrast_sigma);
  if (options.smoothness > 0)
    for (size_t k = 0; k < node_pixel.size(); ++k) {
      const int p = node_pixel[k], px = p % w, py = p / w;
      for (const int q : {px + 1 < w ? p + 1 : -1, py + 1 < h ? p + w : -1}) {
        if (q < 0 || node[static_cast<size_t>(q)] < 0) continue;
        const int j = node[static_cast<size_t>(q)];
        const double d2 = (log_i[k] - log_i[static_cast<size_t>(j)]).squaredNorm();
        PairwiseTerm term;
        term.s = static_cast<int>(k);
        term.t = j;
        term.cost[0][1] = term.cost[1][0] = options.smoothness * std::exp(-d2 * inv_two_sigma2);
        energy.pairwise.push_back(term);
      }
    }

  const std::vector<uint8_t> solution = MinimizeSubmodular(energy, &out.energy);
  for (size_t k = 0; k < node_pixel.size(); ++k) {
    const size_t p = static_cast<size_t>(node_pixel[k]);
    const float before = segment_labels.values()[p], after = solution[k] ? 1.0f : 0.0f;
    if (before == after) continue;
    out.pixel_labels.values()[p] = after;
    (after == 0.0f ? out.to_shadow : out.to_light) += 1;
  }
  out.message = Format("pixel cut over ", out.nodes, " px: ", out.to_shadow, " to shadow, ", out.to_light,
                       " to light, energy ", out.energy);
  return out;
}

}  // namespace sunshift
