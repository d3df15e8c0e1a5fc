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

PixelLayersResult ComputePixelLayers(const View& view, const PixelLighting& lighting, const Image& binary_labels,
                                     const std::vector<ViewSample>& samples, const VertexIrradiance& irradiance,
                                     const Eigen::Vector3d& sun_color, const PixelLayersOptions& options) {
  if (options.matte_band_px < 0 || options.shading_band_px < 0)
    throw Error(Format("stage 6: band widths must be >= 0, got ", options.matte_band_px, " and ",
                       options.shading_band_px));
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
  const Mask band = BoundaryBand(binary, sunward, options.matte_band_px);
  Mask constrained(w, h, 1, 0);
  size_t domain_pixels = 0;
  for (size_t p = 0; p < band.pixel_count(); ++p) {
    if (!sunward.values()[p]) continue;
    ++domain_pixels;
    if (band.values()[p])
      ++out.band_pixels;
    else
      constrained.values()[p] = 1;
  }
  layers.visibility = binary;
  std::string matte_note = "no shadow boundary: binary visibility kept";
  if (out.band_pixels > 0 && out.band_pixels < domain_pixels) {
    out.matte = SolveMatte(guide, sunward, binary, constrained, options.matting);
    for (size_t p = 0; p < band.pixel_count(); ++p)
      if (band.values()[p] && sunward.values()[p]) layers.visibility.values()[p] = out.matte.alpha.values()[p];
    matte_note = Format("matte over ", out.band_pixels, " band px: ", out.matte.message);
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
  out.message = matte_note + "; " + shading_note;
  return out;
}

}  // namespace sunshift
