#include "intrinsic/pixel_layers.h"

#include <algorithm>
#include <cmath>

#include "core/error.h"

namespace sunshift {

Mask BoundaryBand(const Image& values, const Mask& mask, int radius) {
  const int w = values.width(), h = values.height();
  if (!mask.SameSize(values) || values.channels() != 1 || mask.channels() != 1)
    throw InternalError("BoundaryBand: values and mask must be one-channel images of one size");
  Mask edge(w, h, 1, 0);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      if (!mask.at(x, y)) continue;
      const bool shadow = values.at(x, y) < 0.5f;
      if (x + 1 < w && mask.at(x + 1, y) && (values.at(x + 1, y) < 0.5f) != shadow) edge.at(x, y) = edge.at(x + 1, y) = 1;
      if (y + 1 < h && mask.at(x, y + 1) && (values.at(x, y + 1) < 0.5f) != shadow) edge.at(x, y) = edge.at(x, y + 1) = 1;
    }
  // Separable Chebyshev dilation: rows, then columns.
  Mask rows(w, h, 1, 0), band(w, h, 1, 0);
  for (int y = 0; y < h; ++y) {
    int last = -1 - radius;  // last edge pixel seen to the left
    for (int x = 0; x < w; ++x) {
      if (edge.at(x, y)) last = x;
      if (x - last <= radius) rows.at(x, y) = 1;
    }
    last = w + radius;
    for (int x = w - 1; x >= 0; --x) {
      if (edge.at(x, y)) last = x;
      if (last - x <= radius) rows.at(x, y) = 1;
    }
  }
  for (int x = 0; x < w; ++x) {
    int last = -1 - radius;
    for (int y = 0; y < h; ++y) {
      if (rows.at(x, y)) last = y;
      if (y - last <= radius) band.at(x, y) = 1;
    }
    last = h + radius;
    for (int y = h - 1; y >= 0; --y) {
      if (rows.at(x, y)) last = y;
      if (last - y <= radius) band.at(x, y) = 1;
    }
  }
  return band;
}

namespace {

Eigen::Vector3f LogChromaticity(const float* rgb) {
  Eigen::Vector3f l;
  for (int c = 0; c < 3; ++c) l[c] = std::log(std::max(0.0f, rgb[c]) + 1e-4f);
  return l.array() - l.mean();
}

// Pixels labelled light whose proxy normal faces away from the sun (v = 1, S_sun = 0): the sun
// cosine the photo implies, from nearby lit sun-facing pixels of similar chromaticity (see
// PixelLayersOptions::estimate_facing_away_sun); R re-divided there.
void EstimateFacingAwaySun(const Image& rgb, const Mask& covered, const Mask& sunward, const Eigen::Vector3d& sun_color,
                           const PixelLayersOptions& options, IntrinsicLayers* layers, PixelLayersResult* out) {
  const int w = rgb.width(), h = rgb.height(), r = options.facing_away_radius_px;
  const Image reflectance = layers->reflectance;  // of the sun-facing pixels, before any estimate
  std::vector<float> cosines;
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      if (!covered.at(x, y) || sunward.at(x, y) || layers->visibility.at(x, y) < 1.0f) continue;
      ++out->facing_away_lit;
      if (!options.estimate_facing_away_sun) continue;
      const float* ip = rgb.pixel(x, y);
      if (!(std::isfinite(ip[0]) && std::isfinite(ip[1]) && std::isfinite(ip[2]))) continue;
      const Eigen::Vector3f chroma = LogChromaticity(ip);
      cosines.clear();
      for (int qy = std::max(0, y - r); qy <= std::min(h - 1, y + r); ++qy)
        for (int qx = std::max(0, x - r); qx <= std::min(w - 1, x + r); ++qx) {
          if (!covered.at(qx, qy) || !sunward.at(qx, qy) || layers->visibility.at(qx, qy) < 1.0f) continue;
          const float* iq = rgb.pixel(qx, qy);
          if (!(std::isfinite(iq[0]) && std::isfinite(iq[1]) && std::isfinite(iq[2]))) continue;
          if ((LogChromaticity(iq) - chroma).cwiseAbs().sum() >= options.facing_away_chroma) continue;
          float implied[3];
          bool ok = true;
          for (int c = 0; c < 3 && ok; ++c) {
            const float rq = reflectance.at(qx, qy, c), sun = static_cast<float>(sun_color[c]);
            ok = rq > 1e-4f && sun > 1e-6f;
            if (ok)
              implied[c] = (ip[c] / rq - layers->sky_shading.at(x, y, c) - layers->indirect_shading.at(x, y, c)) / sun;
          }
          if (!ok) continue;
          std::sort(implied, implied + 3);
          cosines.push_back(implied[1]);
        }
      if (cosines.empty()) continue;
      const size_t mid = cosines.size() / 2;
      std::nth_element(cosines.begin(), cosines.begin() + mid, cosines.end());
      const float cosine = std::clamp(cosines[mid], 0.0f, 1.0f);
      if (!(cosine > 0.0f)) continue;
      ++out->facing_away_sun;
      for (int c = 0; c < 3; ++c) layers->sun_shading.at(x, y, c) = static_cast<float>(sun_color[c]) * cosine;
    }
  if (out->facing_away_sun > 0) DivideReflectance(rgb, *layers, &layers->reflectance);
}

}  // namespace

PixelLayersResult ComputePixelLayers(const View& view, const PixelLighting& lighting, const Image& binary_labels,
                                     const std::vector<ViewSample>& samples, const VertexIrradiance& irradiance,
                                     const Eigen::Vector3d& sun_color, const PixelLayersOptions& options,
                                     const Image* other_views_shadow) {
  if (options.matte_band_px < 0 || options.shading_band_px < 0)
    throw Error(Format("stage 6: band widths must be >= 0, got ", options.matte_band_px, " and ",
                       options.shading_band_px));
  const VoteTrimapOptions& vt = options.vote_trimap;
  if (vt.enabled && !(vt.margin >= 0.0 && vt.margin < 0.5 && vt.soft_weight >= 0.0 && std::isfinite(vt.soft_weight)))
    throw Error(Format("stage 6: vote tri-map margin must be in [0, 0.5) and soft weight finite >= 0, got ", vt.margin,
                       " and ", vt.soft_weight));
  const int w = view.camera.width(), h = view.camera.height();
  PixelLayersResult out;
  out.layers = ProxyOnlyLayers(view, lighting, sun_color);
  IntrinsicLayers& layers = out.layers;
  if (!binary_labels.empty() && !binary_labels.SameSize(layers.visibility))
    throw InternalError("stage 6: labels and layers differ in size");

  // The guide: the photo with non-finite values zeroed (they are masked in `valid`; the matte
  // still needs a finite colour there).
  Image guide = view.image.rgb;
  for (float& v : guide.values())
    if (!std::isfinite(v)) v = 0.0f;

  // Binary visibility: labels where labelled, the proxy's ṽ elsewhere; attached shadow is 0
  // unless labelled light (trust_labels_when_facing_away).
  Image binary = lighting.visibility;
  Mask sunward(w, h, 1, 0);
  for (size_t p = 0; p < binary.pixel_count(); ++p) {
    if (!lighting.covered.values()[p]) continue;
    sunward.values()[p] = lighting.sun_cosine.values()[p] > 0.0f;
    if (!binary_labels.empty()) {
      const float label = binary_labels.values()[p];
      layers.shadow_label.values()[p] = label;
      if (label == 0.0f) binary.values()[p] = 0.0f;
      if (label == 1.0f) binary.values()[p] = sunward.values()[p] || options.trust_labels_when_facing_away ? 1.0f : 0.0f;
    }
  }

  // Penumbra: matte over the sun-facing pixels, the band along the binary boundaries unknown.
  Mask band = BoundaryBand(binary, sunward, options.matte_band_px);
  // The other views' evidence in the tri-map (VoteTrimapOptions); no voter: today's tri-map.
  Image trimap_values, weights;
  const bool use_votes = vt.enabled && other_views_shadow && !other_views_shadow->empty();
  if (use_votes) {
    if (!other_views_shadow->SameSize(binary) || other_views_shadow->channels() != 1)
      throw InternalError("stage 6: other views' evidence and layers differ in size");
    trimap_values = binary;
    weights.Resize(w, h, 1, 1.0f);
  }
  Mask constrained(w, h, 1, 0);
  size_t domain_pixels = 0;
  for (size_t p = 0; p < band.pixel_count(); ++p) {
    if (!sunward.values()[p]) continue;
    ++domain_pixels;
    const float shadow = use_votes ? other_views_shadow->values()[p] : -1.0f;
    if (shadow >= 0.0f) {
      const float v_hat = std::clamp(1.0f - shadow, 0.0f, 1.0f);
      const bool confident = std::abs(v_hat - 0.5f) > vt.margin;
      if (vt.known_from_evidence) {
        if (!band.values()[p]) trimap_values.values()[p] = v_hat >= 0.5f ? 1.0f : 0.0f;
      } else if (!band.values()[p] && vt.demote && (!confident || (v_hat >= 0.5f) != (binary.values()[p] >= 0.5f))) {
        band.values()[p] = 1;
        ++out.vote_demoted;
      }
      if (!vt.known_from_evidence && band.values()[p] && confident && vt.soft_weight > 0.0) {
        constrained.values()[p] = 1;
        trimap_values.values()[p] = v_hat;
        weights.values()[p] = static_cast<float>(vt.soft_weight);
        ++out.vote_soft;
      }
    }
    if (band.values()[p])
      ++out.band_pixels;
    else
      constrained.values()[p] = 1;
  }
  layers.visibility = binary;
  std::string matte_note = "no shadow boundary: binary visibility kept";
  if (out.band_pixels > 0 && out.band_pixels < domain_pixels) {
    out.matte = use_votes ? SolveMatte(guide, sunward, trimap_values, constrained, options.matting, nullptr, &weights)
                          : SolveMatte(guide, sunward, binary, constrained, options.matting);
    for (size_t p = 0; p < band.pixel_count(); ++p)
      if (band.values()[p] && sunward.values()[p]) layers.visibility.values()[p] = out.matte.alpha.values()[p];
    matte_note = Format("matte over ", out.band_pixels, " band px", use_votes ? Format(" (", out.vote_demoted,
                        " demoted and ", out.vote_soft, " soft-constrained by the other views)") : std::string(),
                        ": ", out.matte.message);
  } else if (out.band_pixels > 0) {
    matte_note = "every sun-facing pixel is in the band: binary visibility kept";
  }

  // Shadings from the vertex pixels, guided by the photo, away from the shadow boundaries.
  std::string shading_note = "shadings splatted from the vertices (barycentric)";
  if (options.propagate_shadings) {
    const Mask shading_band = BoundaryBand(binary, sunward, options.shading_band_px);
    Image values(w, h, 9, 0.0f);
    std::vector<int> hits(static_cast<size_t>(w) * h, 0);
    for (const ViewSample& s : samples) {
      const int x = static_cast<int>(std::floor(s.pixel.x())), y = static_cast<int>(std::floor(s.pixel.y()));
      if (x < 0 || y < 0 || x >= w || y >= h || !lighting.covered.at(x, y) || shading_band.at(x, y)) continue;
      const size_t v = static_cast<size_t>(s.vertex);
      float* dst = values.pixel(x, y);
      for (int c = 0; c < 3; ++c) {
        dst[c] += static_cast<float>(sun_color[c]) * irradiance.sun_cosine[v];
        dst[3 + c] += irradiance.sky_shading(s.vertex, c);
        dst[6 + c] += irradiance.indirect_shading(s.vertex, c);
      }
      ++hits[static_cast<size_t>(y) * w + x];
    }
    Mask known(w, h, 1, 0), domain(w, h, 1, 0);
    for (size_t p = 0; p < hits.size(); ++p) {
      domain.values()[p] = lighting.covered.values()[p] && !shading_band.values()[p];
      if (hits[p] == 0) continue;
      known.values()[p] = 1;
      ++out.constrained_pixels;
      for (int c = 0; c < 9; ++c) values.values()[p * 9 + c] /= static_cast<float>(hits[p]);
    }
    if (out.constrained_pixels > 0) {
      out.shading = PropagateSparse(guide, domain, values, known, options.propagation);
      out.fill = DiffusionFill(out.shading.alpha, domain, lighting.covered, options.diffusion);
      for (size_t p = 0; p < hits.size(); ++p) {
        if (!lighting.covered.values()[p]) continue;
        const float* src = out.fill.values.data() + p * 9;
        for (int c = 0; c < 3; ++c) {
          // S_sun stays 0 on attached shadow (n·ω <= 0), as the proxy-only layers have it.
          layers.sun_shading.values()[p * 3 + c] = sunward.values()[p] ? std::max(0.0f, src[c]) : 0.0f;
          layers.sky_shading.values()[p * 3 + c] = std::max(0.0f, src[3 + c]);
          layers.indirect_shading.values()[p * 3 + c] = std::max(0.0f, src[6 + c]);
        }
      }
      shading_note = Format("shadings propagated from ", out.constrained_pixels, " vertex px: ", out.shading.message,
                            "; band filled: ", out.fill.message);
    } else {
      shading_note = "no vertex pixel outside the band: shadings splatted from the vertices";
    }
  }

  DivideReflectance(view.image.rgb, layers, &layers.reflectance);
  std::string facing_note;
  if (options.trust_labels_when_facing_away) {
    EstimateFacingAwaySun(view.image.rgb, lighting.covered, sunward, sun_color, options, &layers, &out);
    if (out.facing_away_lit > 0)
      facing_note = Format("; ", out.facing_away_lit, " labelled-light px face away by the proxy, ", out.facing_away_sun,
                           " got a sun cosine from lit neighbours");
  }
  out.message = matte_note + "; " + shading_note + facing_note;
  return out;
}

}  // namespace sunshift
