#include "intrinsic/layers.h"

#include <algorithm>
#include <cmath>

#include "core/error.h"

namespace sunshift {

PixelLighting SplatVertexLighting(const RayTracer& tracer, const Camera& camera, const ViewMaps& maps,
                                  const Points3f& vertex_normals, const VertexIrradiance& irradiance,
                                  const Eigen::Vector3d& sun_direction, const PixelLightingOptions& options) {
  const Mesh& mesh = tracer.mesh();
  const int w = camera.width(), h = camera.height();
  PixelLighting out;
  out.covered.Resize(w, h, 1, 0);
  out.normal_world.Resize(w, h, 3);
  out.position_world.Resize(w, h, 3);
  out.sky_shading.Resize(w, h, 3);
  out.indirect_shading.Resize(w, h, 3);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const int tri = maps.triangle_id.at(x, y);
      if (tri < 0) continue;
      out.covered.at(x, y) = 1;
      const Eigen::Vector3f bary = Eigen::Map<const Eigen::Vector3f>(maps.barycentric.pixel(x, y));
      Eigen::Vector3f p = Eigen::Vector3f::Zero(), n = Eigen::Vector3f::Zero(), sky = Eigen::Vector3f::Zero(),
                      ind = Eigen::Vector3f::Zero();
      for (int k = 0; k < 3; ++k) {
        const int v = mesh.triangles(tri, k);
        p += bary[k] * mesh.vertices.row(v).transpose();
        n += bary[k] * vertex_normals.row(v).transpose();
        sky += bary[k] * irradiance.sky_shading.row(v).transpose();
        ind += bary[k] * irradiance.indirect_shading.row(v).transpose();
      }
      const Eigen::Vector3f geometric = tracer.triangle_normals().row(tri).transpose();
      if (!options.smooth_normals || n.norm() < 1e-6f) n = geometric;
      n.normalize();
      for (int c = 0; c < 3; ++c) {
        out.position_world.at(x, y, c) = p[c];
        out.normal_world.at(x, y, c) = n[c];
        out.sky_shading.at(x, y, c) = sky[c];
        out.indirect_shading.at(x, y, c) = ind[c];
      }
    }
  ProxySunVisibility(tracer, out, sun_direction, options.ray_offset, &out.visibility, &out.sun_cosine);
  return out;
}

void ProxySunVisibility(const RayTracer& tracer, const PixelLighting& lighting, const Eigen::Vector3d& sun_direction,
                        double ray_offset, Image* visibility, Image* cosine) {
  const int w = lighting.covered.width(), h = lighting.covered.height();
  const Mesh& mesh = tracer.mesh();
  const float offset = static_cast<float>(ray_offset) *
      std::max((mesh.vertices.colwise().maxCoeff() - mesh.vertices.colwise().minCoeff()).norm(), 1e-6f);
  visibility->Resize(w, h, 1, 1.0f);
  cosine->Resize(w, h, 1, 0.0f);
  std::vector<int> index;
  RayBatch rays;
  rays.origins.resize(static_cast<Eigen::Index>(lighting.covered.pixel_count()), 3);
  rays.directions.resize(rays.origins.rows(), 3);
  const Eigen::RowVector3f omega = sun_direction.cast<float>().transpose();
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      if (!lighting.covered.at(x, y)) continue;
      const Eigen::RowVector3f n = Eigen::Map<const Eigen::RowVector3f>(lighting.normal_world.pixel(x, y));
      // A grazing sun (cos below kGrazingSunCosine) counts as facing away: it adds too little light
      // for any photo to tell lit from shadow (an edge-on wall), and DESIGN.md calls it attached shadow.
      const float dot = n.dot(omega), c = dot > kGrazingSunCosine ? dot : 0.0f;
      cosine->at(x, y) = c;
      if (c <= 0.0f) {
        visibility->at(x, y) = 0.0f;  // attached shadow (DESIGN.md convention)
        continue;
      }
      const Eigen::Index row = static_cast<Eigen::Index>(index.size());
      rays.origins.row(row) = Eigen::Map<const Eigen::RowVector3f>(lighting.position_world.pixel(x, y)) + offset * n;
      rays.directions.row(row) = omega;
      index.push_back(y * w + x);
    }
  rays.origins.conservativeResize(static_cast<Eigen::Index>(index.size()), 3);
  rays.directions.conservativeResize(static_cast<Eigen::Index>(index.size()), 3);
  const std::vector<uint8_t> blocked = tracer.Occluded(rays);
  for (size_t i = 0; i < index.size(); ++i) visibility->values()[static_cast<size_t>(index[i])] = blocked[i] ? 0.0f : 1.0f;
}

void CheckPostPassInputs(const Image& rgb, const Mask& valid, const PixelLighting& lighting,
                         const IntrinsicLayers& l, const char* who) {
  if (rgb.channels() != 3 || valid.channels() != 1 || !valid.SameSize(rgb) || !lighting.covered.SameSize(rgb) ||
      !lighting.sun_cosine.SameSize(rgb) || !l.visibility.SameSize(rgb) || !l.shadow_label.SameSize(rgb) ||
      !l.sun_shading.SameSize(rgb) || !l.sky_shading.SameSize(rgb) || !l.indirect_shading.SameSize(rgb) ||
      !l.reflectance.SameSize(rgb) || l.sun_shading.channels() != 3 || l.sky_shading.channels() != 3 ||
      l.indirect_shading.channels() != 3 || l.reflectance.channels() != 3 || l.visibility.channels() != 1 ||
      l.shadow_label.channels() != 1)
    throw InternalError(Format(who, ": photo, masks, lighting and layers must share one size"));
}

void DivideReflectance(const Image& radiance, const IntrinsicLayers& s, Image* reflectance) {
  const int w = radiance.width(), h = radiance.height();
  reflectance->Resize(w, h, 3);
  for (size_t p = 0; p < radiance.pixel_count(); ++p) {
    const float v = s.visibility.values()[p];
    for (int c = 0; c < 3; ++c) {
      const size_t i = p * 3 + c;
      const float total = v * s.sun_shading.values()[i] + s.sky_shading.values()[i] + s.indirect_shading.values()[i];
      // Guarded: no light at all (cavity, uncovered pixel) gives R = 0, never Inf or NaN.
      const float r = total > 1e-6f ? radiance.values()[i] / total : 0.0f;
      reflectance->values()[i] = std::isfinite(r) ? std::clamp(r, 0.0f, kMaxReflectance) : 0.0f;
    }
  }
}

IntrinsicLayers ProxyOnlyLayers(const View& view, const PixelLighting& lighting, const Eigen::Vector3d& sun_color) {
  const int w = view.camera.width(), h = view.camera.height();
  IntrinsicLayers layers;
  layers.sun_shading.Resize(w, h, 3);
  layers.sky_shading = lighting.sky_shading;
  layers.indirect_shading = lighting.indirect_shading;
  layers.visibility = lighting.visibility;
  layers.shadow_label.Resize(w, h, 1, 0.5f);
  for (size_t p = 0; p < layers.sun_shading.pixel_count(); ++p)
    for (int c = 0; c < 3; ++c)
      layers.sun_shading.values()[p * 3 + c] = static_cast<float>(sun_color[c]) * lighting.sun_cosine.values()[p];
  DivideReflectance(view.image.rgb, layers, &layers.reflectance);
  return layers;
}

std::vector<std::string> LayerChannelNames() {
  std::vector<std::string> names;
  for (const char* layer : {"reflectance", "sun_shading", "sky_shading", "indirect_shading"})
    for (const char* c : {"R", "G", "B"}) names.push_back(std::string(layer) + "." + c);
  names.push_back("visibility.V");
  names.push_back("shadow_label.V");
  return names;
}

Image PackLayers(const IntrinsicLayers& layers) {
  const int w = layers.reflectance.width(), h = layers.reflectance.height();
  Image packed(w, h, 14);
  for (size_t p = 0; p < packed.pixel_count(); ++p) {
    float* out = packed.data() + p * 14;
    int k = 0;
    for (const Image* rgb : {&layers.reflectance, &layers.sun_shading, &layers.sky_shading, &layers.indirect_shading})
      for (int c = 0; c < 3; ++c) out[k++] = rgb->values()[p * 3 + c];
    out[k++] = layers.visibility.values()[p];
    out[k++] = layers.shadow_label.values()[p];
  }
  return packed;
}

}  // namespace sunshift
