#include "intrinsic/shadow_labels.h"

#include <cmath>

#include "core/error.h"

namespace sunshift {

ViewSegments SegmentViewForLabels(const View& view, const PixelLighting& lighting,
                                  const std::vector<ViewSample>& samples, const VertexIrradiance& irradiance,
                                  const Eigen::Vector3d& sun_color, size_t confident_shadow_pixels,
                                  const ShadowLabelOptions& options) {
  ViewSegments out;
  size_t covered = 0;
  for (uint8_t c : lighting.covered.values()) covered += c;
  const double fraction = covered > 0 ? static_cast<double>(confident_shadow_pixels) / covered : 0.0;
  if (fraction < options.min_shadow_fraction) {
    out.why = Format("skipped: confident cast shadow covers ", 100.0 * fraction, " % of the proxy pixels (< ",
                     100.0 * options.min_shadow_fraction, " %)");
    return out;
  }
  out.ran = true;
  Mask mask(view.camera.width(), view.camera.height(), 1, 0);
  for (size_t p = 0; p < mask.pixel_count(); ++p)
    mask.values()[p] = lighting.covered.values()[p] && view.image.valid.values()[p];
  out.segmentation = options.segmenter == ShadowLabelOptions::Segmenter::kSlic
                         ? SlicSegment(view.image.rgb, mask, options.slic)
                         : MeanShiftSegment(view.image.rgb, mask, options.mean_shift);
  const Segmentation& segmentation = out.segmentation;
  out.stats = ComputeSegmentStats(segmentation, view.image.rgb, options.stats);

  // Candidate reflectances (eq. 3.2): R(0) = I / S_env, R(1) = I / (S_sun + S_env), at sample
  // points. The thesis samples the proxy's vertices (millions of MVS points); a proxy of a few
  // tens of thousands of vertices leaves most segments with no vertex inside their 3-px border,
  // so we sample the proxy densely instead: every `pixel_sample_step`-th covered pixel, with the
  // shadings interpolated from the vertices.
  std::vector<Eigen::Vector2i> pixels;
  std::vector<Eigen::Vector3f> r0, r1;
  auto add = [&](int x, int y, const Eigen::Vector3f& env, const Eigen::Vector3f& sun) {
    const Eigen::Vector3f image = Eigen::Map<const Eigen::Vector3f>(view.image.rgb.pixel(x, y));
    Eigen::Vector3f a, b;
    for (int c = 0; c < 3; ++c) {
      if (!(env[c] > 1e-6f)) return;  // cavity: no R(0)
      a[c] = image[c] / env[c];
      b[c] = image[c] / (env[c] + sun[c]);
      if (!std::isfinite(a[c]) || !std::isfinite(b[c])) return;
    }
    pixels.emplace_back(x, y);
    r0.push_back(a);
    r1.push_back(b);
  };
  if (options.pixel_sample_step > 0) {
    for (int y = 0; y < view.camera.height(); y += options.pixel_sample_step)
      for (int x = 0; x < view.camera.width(); x += options.pixel_sample_step) {
        if (!mask.at(x, y)) continue;
        Eigen::Vector3f env, sun;
        for (int c = 0; c < 3; ++c) {
          env[c] = lighting.sky_shading.at(x, y, c) + lighting.indirect_shading.at(x, y, c);
          sun[c] = static_cast<float>(sun_color[c]) * lighting.sun_cosine.at(x, y);
        }
        add(x, y, env, sun);
      }
  } else {
    for (const ViewSample& s : samples) {
      const int x = static_cast<int>(s.pixel.x()), y = static_cast<int>(s.pixel.y());
      if (x < 0 || y < 0 || x >= view.camera.width() || y >= view.camera.height() || !mask.at(x, y)) continue;
      const Eigen::Vector3f env = irradiance.sky_shading.row(s.vertex).transpose() +
                                  irradiance.indirect_shading.row(s.vertex).transpose();
      add(x, y, env, sun_color.cast<float>() * irradiance.sun_cosine[static_cast<size_t>(s.vertex)]);
    }
  }
  out.reflectances = AggregateSamples(segmentation, pixels, r0, r1);
  out.samples = static_cast<int>(pixels.size());
  if (options.refine_pixels) {
    const int w = view.camera.width(), h = view.camera.height();
    out.env_shading.Resize(w, h, 3, 0.0f);
    out.sun_shading.Resize(w, h, 3, 0.0f);
    for (size_t p = 0; p < out.env_shading.pixel_count(); ++p)
      for (int c = 0; c < 3; ++c) {
        out.env_shading.values()[p * 3 + c] =
            lighting.sky_shading.values()[p * 3 + c] + lighting.indirect_shading.values()[p * 3 + c];
        out.sun_shading.values()[p * 3 + c] = static_cast<float>(sun_color[c]) * lighting.sun_cosine.values()[p];
      }
  }
  if (options.split_terminators) out.mask = std::move(mask);
  return out;
}

ViewShadowLabels LabelSegmentedView(const ViewSegments& segments, const View& view, const PixelLighting& lighting,
                                    const ShadowLabelOptions& options, const Image* fused_shadow) {
  ViewShadowLabels out;
  if (!segments.ran) {
    out.why = segments.why;
    return out;
  }
  const Segmentation& segmentation = segments.segmentation;
  const std::vector<SegmentStats>& stats = segments.stats;
  const SegmentReflectances& reflectances = segments.reflectances;
  if (options.proxy_prior) {
    // Fraction of each segment's pixels in the proxy's shadow: cast shadow counts 1, facing away
    // from the sun (attached) facing_away_prior.
    std::vector<float> proxy_shadow(segmentation.count, 0.0f);
    std::vector<int> pixel_count(segmentation.count, 0);
    for (size_t p = 0; p < segmentation.labels.pixel_count(); ++p) {
      const int s = segmentation.labels.data()[p];
      if (s < 0) continue;
      ++pixel_count[s];
      proxy_shadow[s] += !(lighting.sun_cosine.values()[p] > 0.0f) ? static_cast<float>(options.facing_away_prior)
                                                                   : lighting.visibility.values()[p] < 0.5f ? 1.0f : 0.0f;
    }
    for (int s = 0; s < segmentation.count; ++s) proxy_shadow[s] = pixel_count[s] ? proxy_shadow[s] / pixel_count[s] : 0.0f;
    if (fused_shadow && !fused_shadow->empty()) {
      std::vector<float> votes(segmentation.count, 0.0f);
      std::vector<int> voters(segmentation.count, 0);
      for (size_t p = 0; p < segmentation.labels.pixel_count(); ++p) {
        const int s = segmentation.labels.data()[p];
        const float f = fused_shadow->values()[p];
        if (s < 0 || f < 0.0f) continue;
        votes[s] += f;
        ++voters[s];
      }
      const float beta = static_cast<float>(options.fusion_weight);
      for (int s = 0; s < segmentation.count; ++s)
        if (voters[s] > 0) proxy_shadow[s] = (1.0f - beta) * proxy_shadow[s] + beta * votes[s] / voters[s];
    }
    out.labelling = LabelShadowsWithPrior(segmentation, stats, reflectances, proxy_shadow, options.labelling, options.prior);
  } else {
    out.labelling = LabelShadows(segmentation, stats, reflectances, options.labelling);
  }
  out.ran = true;
  out.segments = segmentation.count;
  out.samples = segments.samples;
  out.pixel_labels = out.labelling.pixel_labels;
  std::string refine_note;
  if (options.refine_pixels) {
    out.refinement = RefinePixelLabels(view.image.rgb, segmentation, out.pixel_labels, segments.env_shading,
                                       segments.sun_shading, options.pixel_refine);
    out.pixel_labels = out.refinement.pixel_labels;
    refine_note = "; " + out.refinement.message;
  }
  if (options.split_terminators) {
    out.terminator_split =
        SplitAtPhotoTerminator(view.image.rgb, segments.mask, out.pixel_labels, lighting.sun_cosine, options.terminator_split);
    out.pixel_labels = out.terminator_split.pixel_labels;
    refine_note += "; " + out.terminator_split.message;
  }
  out.why = Format("labelled ", segmentation.count, " segments (",
                   options.segmenter == ShadowLabelOptions::Segmenter::kSlic ? "SLIC" : "mean-shift", ") from ",
                   segments.samples, options.pixel_sample_step > 0 ? " pixel" : " vertex", " samples: ", out.labelling.message, refine_note);
  return out;
}

ViewShadowLabels LabelViewShadows(const View& view, const PixelLighting& lighting,
                                  const std::vector<ViewSample>& samples, const VertexIrradiance& irradiance,
                                  const Eigen::Vector3d& sun_color, size_t confident_shadow_pixels,
                                  const ShadowLabelOptions& options, const Image* fused_shadow) {
  const ViewSegments segments =
      SegmentViewForLabels(view, lighting, samples, irradiance, sun_color, confident_shadow_pixels, options);
  return LabelSegmentedView(segments, view, lighting, options, fused_shadow);
}

std::vector<Image> FuseLabelsAcrossViews(const std::vector<std::vector<ViewSample>>& samples,
                                         const std::vector<Image>& pixel_labels,
                                         const std::vector<const PixelLighting*>& lighting, int vertex_count) {
  const size_t views = samples.size();
  SUNSHIFT_CHECK(pixel_labels.size() == views && lighting.size() == views && vertex_count >= 0);
  // Per vertex and view: -1 no vote, 0 shadow, 1 light.
  std::vector<int> shadow_votes(static_cast<size_t>(vertex_count), 0), all_votes(static_cast<size_t>(vertex_count), 0);
  std::vector<std::vector<int8_t>> vote(views);
  auto vote_of = [&](size_t k, const ViewSample& s) -> int8_t {
    const Image& labels = pixel_labels[k];
    if (labels.empty()) return -1;
    const int x = static_cast<int>(s.pixel.x()), y = static_cast<int>(s.pixel.y());
    if (x < 0 || y < 0 || x >= labels.width() || y >= labels.height()) return -1;
    if (!(lighting[k]->sun_cosine.at(x, y) > 0.0f)) return -1;
    const float label = labels.at(x, y);
    return label == 0.0f ? 0 : label == 1.0f ? 1 : -1;
  };
  for (size_t k = 0; k < views; ++k) {
    vote[k].resize(samples[k].size());
    for (size_t i = 0; i < samples[k].size(); ++i) {
      const ViewSample& s = samples[k][i];
      SUNSHIFT_CHECK(s.vertex >= 0 && s.vertex < vertex_count);
      vote[k][i] = vote_of(k, s);
      if (vote[k][i] < 0) continue;
      ++all_votes[static_cast<size_t>(s.vertex)];
      shadow_votes[static_cast<size_t>(s.vertex)] += vote[k][i] == 0;
    }
  }
  std::vector<Image> fused(views);
  for (size_t k = 0; k < views; ++k) {
    if (pixel_labels[k].empty()) continue;
    fused[k].Resize(pixel_labels[k].width(), pixel_labels[k].height(), 1, -1.0f);
    for (size_t i = 0; i < samples[k].size(); ++i) {
      const ViewSample& s = samples[k][i];
      const int x = static_cast<int>(s.pixel.x()), y = static_cast<int>(s.pixel.y());
      if (x < 0 || y < 0 || x >= fused[k].width() || y >= fused[k].height()) continue;
      const size_t v = static_cast<size_t>(s.vertex);
      const int own = vote[k][i] < 0 ? 0 : 1, own_shadow = vote[k][i] == 0;
      const int others = all_votes[v] - own;
      if (others > 0) fused[k].at(x, y) = static_cast<float>(shadow_votes[v] - own_shadow) / others;
    }
  }
  return fused;
}

IntrinsicLayers LabelledLayers(const View& view, const PixelLighting& lighting, const Image& pixel_labels,
                               const Eigen::Vector3d& sun_color) {
  IntrinsicLayers layers = ProxyOnlyLayers(view, lighting, sun_color);
  if (pixel_labels.empty()) return layers;
  if (!pixel_labels.SameSize(layers.visibility)) throw InternalError("labels and layers differ in size");
  for (size_t p = 0; p < pixel_labels.pixel_count(); ++p) {
    if (!lighting.covered.values()[p]) continue;
    const float label = pixel_labels.values()[p];
    layers.shadow_label.values()[p] = label;
    if (label == 0.0f) layers.visibility.values()[p] = 0.0f;
    if (label == 1.0f) layers.visibility.values()[p] = lighting.sun_cosine.values()[p] > 0.0f ? 1.0f : 0.0f;
  }
  DivideReflectance(view.image.rgb, layers, &layers.reflectance);
  return layers;
}

}  // namespace sunshift
