#include "pipeline/evaluate.h"

#include <array>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <map>
#include <sstream>

#include "core/error.h"
#include "core/metrics.h"
#include "geometry/raytracer.h"
#include "geometry/view_maps.h"
#include "intrinsic/layers.h"
#include "io/image_io.h"
#include "lighting/gather.h"
#include "pipeline/refined_proxy.h"
#include "pipeline/relight.h"
#include "relight/relight.h"

namespace sunshift {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

constexpr const char* kPendingProxyOnly = "pending (lighting stage, issue 4)";
constexpr const char* kPendingGtLayers = "pending (no gt/relit/<tag>/<view>/ layers in this scene)";
constexpr const char* kMissing = "missing";

struct GtLayers {
  Image reflectance, sun_shading, sky_shading, indirect_shading;
  Image visibility;  // 1 channel
  Mask sky;          // 1 = sky pixel
};

Image ReadRgb(const std::string& path, int w, int h) {
  LoadedImage image = ReadImageRgb(path, ColorSpace::kLinear, w, h);
  return std::move(image.rgb);
}

Image ReadFirstChannel(const std::string& path, int w, int h) {
  const Image all = ReadImageChannels(path);
  if (all.width() != w || all.height() != h)
    throw Error(Format(path, ": image is ", all.width(), "x", all.height(), ", expected ", w, "x", h));
  Image out(w, h, 1);
  for (size_t i = 0; i < out.pixel_count(); ++i) out.values()[i] = all.values()[i * all.channels()];
  return out;
}

GtLayers ReadGt(const fs::path& dir, int w, int h) {
  GtLayers gt;
  gt.reflectance = ReadRgb((dir / "reflectance.exr").string(), w, h);
  gt.sun_shading = ReadRgb((dir / "sun_shading.exr").string(), w, h);
  gt.sky_shading = ReadRgb((dir / "sky_shading.exr").string(), w, h);
  gt.indirect_shading = ReadRgb((dir / "indirect_shading.exr").string(), w, h);
  gt.visibility = ReadFirstChannel((dir / "visibility.exr").string(), w, h);
  gt.sky.Resize(w, h, 1, 0);
  const fs::path sky_path = dir / "sky_mask.exr";
  if (fs::exists(sky_path)) {
    const Image sky = ReadFirstChannel(sky_path.string(), w, h);
    for (size_t i = 0; i < sky.pixel_count(); ++i) gt.sky.values()[i] = sky.values()[i] > 0.5f;
  }
  return gt;
}

// S = v·S_sun + S_sky + S_ind (DESIGN.md image model).
Image TotalShading(const Image& visibility, const Image& sun, const Image& sky, const Image& indirect) {
  Image total(sun.width(), sun.height(), 3);
  for (size_t p = 0; p < total.pixel_count(); ++p)
    for (int c = 0; c < 3; ++c)
      total.values()[p * 3 + c] = visibility.values()[p] * sun.values()[p * 3 + c] +
                                  sky.values()[p * 3 + c] + indirect.values()[p * 3 + c];
  return total;
}

Mask ShadowMask(const Image& visibility) {
  Mask shadow(visibility.width(), visibility.height(), 1, 0);
  for (size_t i = 0; i < shadow.pixel_count(); ++i) shadow.values()[i] = visibility.values()[i] < 0.5f;
  return shadow;  // DESIGN.md: shadow = v_sun < 0.5
}

Image LayersShading(const IntrinsicLayers& l) {
  return TotalShading(l.visibility, l.sun_shading, l.sky_shading, l.indirect_shading);
}

// `gt_layers`: the GT-layer upper bound where the figure has one (relit views), else null.
json Figure(const json& sunshift_value, double identity, const json& proxy_only, const json& gt_layers = nullptr) {
  json f = {{"sunshift", sunshift_value}, {"identity", identity}, {"proxy_only", proxy_only}};
  if (!gt_layers.is_null()) f["gt_layers"] = gt_layers;
  return f;
}

// Mean over views of every numeric leaf; a leaf that is a string in any view stays that string.
json Summarise(const std::vector<json>& views) {
  json summary = json::object();
  std::function<void(const json&, json&, int)> add = [&](const json& v, json& acc, int depth) {
    for (auto it = v.begin(); it != v.end(); ++it) {
      if (depth == 0 && (it.key() == "name" || it.key() == "valid_pixels")) continue;
      if (it->is_object()) {
        add(*it, acc[it.key()], depth + 1);
      } else if (it->is_number()) {
        json& slot = acc[it.key()];
        if (slot.is_null()) slot = {{"sum", 0.0}, {"n", 0}};
        if (slot.is_object()) {
          slot["sum"] = slot["sum"].get<double>() + it->get<double>();
          slot["n"] = slot["n"].get<int>() + 1;
        }
      } else {
        acc[it.key()] = *it;
      }
    }
  };
  for (const json& v : views) add(v, summary, 0);
  std::function<void(json&)> finish = [&](json& node) {
    for (auto it = node.begin(); it != node.end(); ++it) {
      if (it->is_object() && it->contains("sum") && it->contains("n") && it->size() == 2) {
        const int n = (*it)["n"].get<int>();
        *it = n > 0 ? json((*it)["sum"].get<double>() / n) : json(nullptr);
      } else if (it->is_object()) {
        finish(*it);
      }
    }
  };
  finish(summary);
  return summary;
}

std::map<std::string, fs::path> RelitTags(const fs::path& gt_dir) {
  std::map<std::string, fs::path> tags;  // sorted: deterministic report order
  const fs::path relit = gt_dir / "relit";
  std::error_code ec;
  if (!fs::is_directory(relit, ec)) return tags;
  for (const auto& entry : fs::directory_iterator(relit))
    if (entry.is_directory() && fs::exists(entry.path() / "sun.json"))
      tags[entry.path().filename().string()] = entry.path();
  return tags;
}

std::optional<Eigen::Vector3d> ReadColor(const fs::path& path, const std::vector<std::string>& keys) {
  std::ifstream file(path);
  if (!file) return std::nullopt;
  json doc;
  try {
    doc = json::parse(file);
  } catch (const json::parse_error& e) {
    throw Error(Format(path.string(), ": invalid JSON: ", e.what()));
  }
  const json* node = &doc;
  for (const std::string& key : keys) {
    if (!node->is_object() || !node->contains(key)) return std::nullopt;
    node = &(*node)[key];
  }
  if (!node->is_array() || node->size() != 3)
    throw Error(Format(path.string(), ": '", keys.back(), "' must be an array of 3 numbers"));
  return Eigen::Vector3d((*node)[0].get<double>(), (*node)[1].get<double>(), (*node)[2].get<double>());
}

// Per proxy vertex, the pixel (y·w + x) where the view sees it: the vertex projects onto a valid
// pixel whose camera ray hits the proxy within 2 % of the vertex's depth (not hidden); -1 elsewhere.
std::vector<int32_t> SeenVertices(const Mesh& proxy, const Camera& camera, const ViewMaps& maps, const Mask& valid) {
  std::vector<int32_t> seen(proxy.vertex_count(), -1);
  const Eigen::Matrix3d rotation = camera.camera_from_world_rotation();
  const Eigen::Vector3d translation = camera.camera_from_world_translation();
  for (size_t v = 0; v < seen.size(); ++v) {
    const Eigen::Vector3d x = proxy.vertices.row(static_cast<Eigen::Index>(v)).transpose().cast<double>();
    const double depth = (rotation * x + translation).z();
    const std::optional<Eigen::Vector2d> pixel = camera.ImageFromWorld(x);
    if (!pixel || !(depth > 0.0)) continue;
    const int px = static_cast<int>(std::floor(pixel->x())), py = static_cast<int>(std::floor(pixel->y()));
    if (px < 0 || py < 0 || px >= camera.width() || py >= camera.height() || !valid.at(px, py)) continue;
    if (std::abs(maps.depth_m.at(px, py) - depth) <= 0.02 * depth) seen[v] = py * camera.width() + px;
  }
  return seen;
}

// Agreement of the relit shadows of overlapping views (issue 6 item 2): over every pair of views
// that both see a proxy vertex, facing the new sun (n · ω' >= 0.25 in both: attached shadow would
// agree trivially), the fraction of pairs where one view has it in shadow (v' < 0.5) and the other
// not. One shadow moved consistently in every view gives 0.
struct ViewAgreement {
  size_t pairs = 0, disagree = 0;
  double Fraction() const { return pairs ? static_cast<double>(disagree) / static_cast<double>(pairs) : 0.0; }
};

ViewAgreement RelitViewAgreement(const std::vector<std::vector<int32_t>>& seen, const std::vector<const Image*>& relit,
                                 const std::vector<const Image*>& normals, const Eigen::Vector3d& sun) {
  ViewAgreement out;
  const Eigen::Vector3f omega = sun.normalized().cast<float>();
  const size_t n_vertices = seen.empty() ? 0 : seen[0].size();
  for (size_t vertex = 0; vertex < n_vertices; ++vertex)
    for (size_t i = 0; i < seen.size(); ++i) {
      const int32_t pi = seen[i][vertex];
      if (pi < 0 || !relit[i]) continue;
      if (Eigen::Map<const Eigen::Vector3f>(normals[i]->data() + 3 * pi).dot(omega) < 0.25f) continue;
      for (size_t j = i + 1; j < seen.size(); ++j) {
        const int32_t pj = seen[j][vertex];
        if (pj < 0 || !relit[j]) continue;
        if (Eigen::Map<const Eigen::Vector3f>(normals[j]->data() + 3 * pj).dot(omega) < 0.25f) continue;
        ++out.pairs;
        out.disagree += (relit[i]->values()[static_cast<size_t>(pi)] < 0.5f) !=
                        (relit[j]->values()[static_cast<size_t>(pj)] < 0.5f);
      }
    }
  return out;
}

// Where the relit shadow is wrong (issue 6): per valid pixel, a false shadow (predicted, not in the
// GT new shadow) is attached by the proxy's normals (n · ω' <= 0), photographed (in the GT capture
// shadow: a shadow that should have left and stayed) or arrived (neither: a shadow moved or cast
// where there is none); a missed shadow (in the GT new shadow, predicted lit) was photographed (a
// shadow that should have stayed and left) or unarrived. Each also counted when it lies within
// 2 px of the GT new shadow's boundary (a misplaced edge rather than a wrong shadow). Fractions of
// the valid pixels.
json RelitShadowErrors(const Mask& predicted, const Mask& truth_new, const Mask& truth_photo, const Image& normals,
                       const Eigen::Vector3d& sun, const Mask& valid) {
  const int w = valid.width(), h = valid.height();
  const Eigen::Vector3f omega = sun.normalized().cast<float>();
  // Pixels within 2 px (Chebyshev) of both a shadow and a lit valid pixel of the GT new shadow.
  constexpr int kBand = 2;
  std::vector<uint8_t> near_edge(valid.pixel_count(), 0);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      bool shadow = false, lit = false;
      for (int dy = -kBand; dy <= kBand; ++dy)
        for (int dx = -kBand; dx <= kBand; ++dx) {
          const int qx = x + dx, qy = y + dy;
          if (qx < 0 || qy < 0 || qx >= w || qy >= h || !valid.at(qx, qy)) continue;
          (truth_new.at(qx, qy) ? shadow : lit) = true;
        }
      near_edge[static_cast<size_t>(y) * w + x] = shadow && lit;
    }
  size_t n = 0, false_attached = 0, false_photographed = 0, false_arrived = 0, false_near = 0;
  size_t missed_photographed = 0, missed_unarrived = 0, missed_near = 0;
  for (size_t p = 0; p < valid.pixel_count(); ++p) {
    if (!valid.values()[p]) continue;
    ++n;
    const bool shadow = predicted.values()[p], truth = truth_new.values()[p], photo = truth_photo.values()[p];
    if (shadow && !truth) {
      const bool attached = Eigen::Map<const Eigen::Vector3f>(normals.data() + 3 * p).dot(omega) <= 0.0f;
      ++(attached ? false_attached : photo ? false_photographed : false_arrived);
      false_near += near_edge[p];
    } else if (!shadow && truth) {
      ++(photo ? missed_photographed : missed_unarrived);
      missed_near += near_edge[p];
    }
  }
  const double scale = n ? 1.0 / static_cast<double>(n) : 0.0;
  return {{"false_attached", false_attached * scale},
          {"false_photographed", false_photographed * scale},
          {"false_arrived", false_arrived * scale},
          {"false_near_edge", false_near * scale},
          {"missed_photographed", missed_photographed * scale},
          {"missed_unarrived", missed_unarrived * scale},
          {"missed_near_edge", missed_near * scale}};
}

}  // namespace

json Evaluate(const Scene& input_scene, const EvaluateOptions& options, const Progress& progress) {
  // The proxy decompose used (its --refine-proxy mesh, where it ran): coverage, baselines, relight.
  Scene recorded_scene = input_scene;
  UseRecordedProxy(&recorded_scene, options.out_dir);
  const Scene& scene = recorded_scene;
  if (!scene.gt_path) throw Error(Format(scene.root, ": scene.json has no 'gt' folder: nothing to evaluate against"));
  const fs::path gt_dir(*scene.gt_path), out_dir(options.out_dir);
  std::error_code ec;
  if (!fs::is_directory(gt_dir, ec)) throw Error(Format(gt_dir.string(), ": ground-truth folder not found"));
  if (!fs::is_directory(out_dir, ec)) throw Error(Format(out_dir.string(), ": output folder not found"));
  const std::map<std::string, fs::path> tags = RelitTags(gt_dir);
  std::map<std::string, Eigen::Vector3d> tag_sun;
  for (const auto& [tag, dir] : tags) {
    const std::optional<Eigen::Vector3d> d = ReadColor(dir / "sun.json", {"sun_direction"});
    if (!d || !(d->norm() > 0)) throw Error(Format((dir / "sun.json").string(), ": needs a non-zero 'sun_direction'"));
    tag_sun[tag] = d->normalized();
  }
  const auto tracer_ptr = std::make_shared<const RayTracer>(scene.proxy);
  const RayTracer& tracer = *tracer_ptr;
  // The method and the proxy-only baseline are relit here for each GT sun, through the same
  // relight step (stage 9) as `sunshift relight`, from decompose's layers and lighting.json.
  const std::optional<Eigen::Vector3d> estimated_color = ReadColor(out_dir / "lighting.json", {"sun", "color"});
  std::optional<LightingModel> model;
  if (estimated_color) model = ReadLightingModel((out_dir / "lighting.json").string());
  // The GT relit renders keep the Sun lamp's colour and strength for every sun (gt/relit/*/sun.json
  // "sun_color" = gt/lighting.json's): relight with a fixed sun radiance to compare like with like.
  const std::optional<Eigen::Vector3d> gt_capture_color = ReadColor(gt_dir / "lighting.json", {"sun_color"});
  std::map<std::string, SunRadiance> tag_radiance;
  for (const auto& [tag, dir] : tags) {
    const std::optional<Eigen::Vector3d> c = ReadColor(dir / "sun.json", {"sun_color"});
    tag_radiance[tag] = c && gt_capture_color && (*c - *gt_capture_color).norm() <= 1e-6 * gt_capture_color->norm()
                            ? SunRadiance::kFixed : SunRadiance::kAtmosphere;
  }
  // The weights each GT sun is relit with: the method, the proxy-only baseline and the GT-layer bound
  // share them (bench/relight_weights.py fits the ones the GT renders call for).
  std::map<std::string, RelightWeights> tag_weights;
  json relit_weights = json::object();
  if (model) {
    const RelightWeightModel weight_model(*model);
    for (const auto& [tag, sun] : tag_sun) {
      std::string why;
      const RelightWeights& w = tag_weights[tag] = weight_model.Derive(sun, tag_radiance[tag], &why);
      relit_weights[tag] = {{"sun", {w.sun.x(), w.sun.y(), w.sun.z()}},
                            {"sky", {w.sky.x(), w.sky.y(), w.sky.z()}},
                            {"indirect", {w.indirect.x(), w.indirect.y(), w.indirect.z()}},
                            {"why", why}};
    }
  }
  const json pending_proxy = fs::exists(out_dir / "baselines" / "proxy_only") ? json(kMissing) : json(kPendingProxyOnly);
  const fs::path caster_dir = options.casters_from.empty() ? out_dir : fs::path(options.casters_from);
  if (!options.casters_from.empty() && !fs::is_directory(caster_dir / "layers", ec))
    throw Error(Format((caster_dir / "layers").string(), ": layers folder of the casters not found"));
  std::shared_ptr<const Mesh> fused_caster;
  FusionCounts fusion_counts;
  std::string fusion_source;
  if (options.fused_casters && model)
    fused_caster = LoadOrBuildFusedCaster(scene, tracer_ptr, *model, caster_dir.string(), &fusion_counts, &fusion_source);
  // For the agreement between views: per view, the vertices it sees, its normals and relit v' per tag.
  enum Relit { kMethod, kProxyOnly, kGtNew, kRelitKinds };
  std::vector<std::vector<int32_t>> seen_vertices(scene.views.size());
  std::vector<Image> view_normals(scene.views.size());
  std::map<std::string, std::vector<std::array<std::optional<Image>, kRelitKinds>>> relit_v;
  for (const auto& [tag, dir] : tags) relit_v[tag].resize(scene.views.size());

  std::vector<json> views;
  for (size_t i = 0; i < scene.views.size(); ++i) {
    const View& view = scene.views[i];
    progress.Report("eval", static_cast<double>(i) / scene.views.size());
    const int w = view.camera.width(), h = view.camera.height();
    if (view.image.rgb.empty()) throw InternalError("Evaluate needs the scene's images loaded");
    const GtLayers gt = ReadGt(gt_dir / view.name, w, h);
    const ViewMaps maps = RenderViewMaps(tracer, view.camera);

    // Valid pixels: the proxy covers them, they are not sky, the input is not clipped there.
    Mask valid(w, h, 1, 0);
    size_t valid_count = 0;
    for (size_t p = 0; p < valid.pixel_count(); ++p) {
      valid.values()[p] = maps.triangle_id.values()[p] >= 0 && !gt.sky.values()[p] && view.image.valid.values()[p];
      valid_count += valid.values()[p];
    }
    seen_vertices[i] = SeenVertices(scene.proxy, view.camera, maps, valid);
    view_normals[i] = maps.normal_world;
    const Image gt_shading = TotalShading(gt.visibility, gt.sun_shading, gt.sky_shading, gt.indirect_shading);
    const Mask gt_shadow = ShadowMask(gt.visibility);
    const Image flat(w, h, 3, 1.0f);
    const Mask no_shadow(w, h, 1, 0);

    const std::optional<IntrinsicLayers> method =
        ReadLayersFile((out_dir / "layers" / (view.name + ".exr")).string(), w, h);
    const std::optional<IntrinsicLayers> proxy =
        ReadLayersFile((out_dir / "baselines" / "proxy_only" / (view.name + ".exr")).string(), w, h);
    // score(layers) for the method and the proxy-only baseline; "missing"/"pending" without them.
    auto both = [&](auto score, double identity) {
      return Figure(method ? json(score(*method)) : json(kMissing), identity,
                    proxy ? json(score(*proxy)) : pending_proxy);
    };
    auto shadow_of = [&](const IntrinsicLayers& l) { return ScoreMasks(ShadowMask(l.visibility), gt_shadow, valid); };
    const MaskScores identity_shadow = ScoreMasks(no_shadow, gt_shadow, valid);

    json v;
    v["name"] = view.name;
    v["valid_pixels"] = valid_count;
    v["reflectance"]["lmse"] = both([&](const IntrinsicLayers& l) { return Lmse(l.reflectance, gt.reflectance, valid); },
                                    Lmse(view.image.rgb, gt.reflectance, valid));
    v["reflectance"]["si_mse"] = both([&](const IntrinsicLayers& l) { return ScaleInvariantMse(l.reflectance, gt.reflectance, valid); },
                                      ScaleInvariantMse(view.image.rgb, gt.reflectance, valid));
    v["shading"]["lmse"] = both([&](const IntrinsicLayers& l) { return Lmse(LayersShading(l), gt_shading, valid); },
                                Lmse(flat, gt_shading, valid));
    v["shading"]["si_mse"] = both([&](const IntrinsicLayers& l) { return ScaleInvariantMse(LayersShading(l), gt_shading, valid); },
                                  ScaleInvariantMse(flat, gt_shading, valid));
    v["shadow"]["precision"] = both([&](const IntrinsicLayers& l) { return shadow_of(l).precision; }, identity_shadow.precision);
    v["shadow"]["recall"] = both([&](const IntrinsicLayers& l) { return shadow_of(l).recall; }, identity_shadow.recall);
    v["shadow"]["f1"] = both([&](const IntrinsicLayers& l) { return shadow_of(l).f1; }, identity_shadow.f1);
    v["shadow"]["iou"] = both([&](const IntrinsicLayers& l) { return shadow_of(l).iou; }, identity_shadow.iou);
    v["shadow"]["gt_shadow_fraction"] = valid_count ? static_cast<double>(identity_shadow.false_negative) / valid_count : 0.0;

    std::optional<ViewRelighter> method_relighter, proxy_relighter;
    if (model && method)
      method_relighter = MakeViewRelighter(view, scene.proxy, tracer_ptr, *model,
                                           (out_dir / "layers" / (view.name + ".exr")).string(), ShadowSource::kCaster,
                                           fused_caster, (caster_dir / "layers" / (view.name + ".exr")).string());
    if (model && proxy)
      proxy_relighter = MakeViewRelighter(view, scene.proxy, tracer_ptr, *model,
                                          (out_dir / "baselines" / "proxy_only" / (view.name + ".exr")).string(),
                                          ShadowSource::kProxy);
    for (const auto& [tag, dir] : tags) {
      const Image truth = ReadRgb((dir / (view.name + ".exr")).string(), w, h);
      std::optional<RelightResult> relit, proxy_relit;
      if (method_relighter) relit = method_relighter->Relight(tag_sun[tag], tag_radiance[tag]);
      if (proxy_relighter) proxy_relit = proxy_relighter->Relight(tag_sun[tag], tag_radiance[tag]);
      // The GT-layer upper bound (DESIGN.md): GT reflectance and shadings of the capture with the GT
      // new visibility and sun shading (gt/relit/<tag>/<view>/), through the same weights. What it
      // misses is the relight model's own error (the weights' sky and indirect approximations).
      const fs::path gt_new = dir / view.name;
      std::optional<Image> bound;
      std::optional<Mask> gt_new_shadow;
      if (fs::exists(gt_new / "visibility.exr") && fs::exists(gt_new / "sun_shading.exr")) {
        const Image v_new = ReadFirstChannel((gt_new / "visibility.exr").string(), w, h);
        const Image s_new = ReadRgb((gt_new / "sun_shading.exr").string(), w, h);
        const RelightWeights weights = model ? tag_weights[tag] : RelightWeights();
        Image out;
        Recombine({view.image.rgb, valid, gt.reflectance, gt.sky_shading, gt.indirect_shading, v_new,
                   NewSunShading::Given(s_new), weights},
                  &out);
        bound = std::move(out);
        gt_new_shadow = ShadowMask(v_new);
        relit_v[tag][i][kGtNew] = v_new;
      }
      if (relit) relit_v[tag][i][kMethod] = relit->visibility;
      if (proxy_relit) relit_v[tag][i][kProxyOnly] = proxy_relit->visibility;
      for (const bool srgb : {false, true})
        v["relit"][tag][srgb ? "psnr_srgb" : "psnr_linear"] =
            Figure(relit ? json(Psnr(relit->radiance, truth, valid, srgb)) : json(kMissing),
                   Psnr(view.image.rgb, truth, valid, srgb),
                   proxy_relit ? json(Psnr(proxy_relit->radiance, truth, valid, srgb)) : pending_proxy,
                   bound ? json(Psnr(*bound, truth, valid, srgb)) : json(kPendingGtLayers));
      // The moved shadows themselves, against the GT new visibility: "identity" keeps the photo's
      // shadows where they were (GT capture visibility).
      if (gt_new_shadow) {
        auto f1 = [&](const Image& visibility) { return ScoreMasks(ShadowMask(visibility), *gt_new_shadow, valid); };
        const MaskScores unmoved = ScoreMasks(gt_shadow, *gt_new_shadow, valid);
        v["relit"][tag]["shadow_f1"] = Figure(relit ? json(f1(relit->visibility).f1) : json(kMissing), unmoved.f1,
                                              proxy_relit ? json(f1(proxy_relit->visibility).f1) : pending_proxy);
        v["relit"][tag]["shadow_iou"] = Figure(relit ? json(f1(relit->visibility).iou) : json(kMissing), unmoved.iou,
                                               proxy_relit ? json(f1(proxy_relit->visibility).iou) : pending_proxy);
        json& errors = v["relit"][tag]["shadow_errors"];
        if (relit)
          errors["sunshift"] = RelitShadowErrors(ShadowMask(relit->visibility), *gt_new_shadow, gt_shadow,
                                                 maps.normal_world, tag_sun[tag], valid);
        if (proxy_relit)
          errors["proxy_only"] = RelitShadowErrors(ShadowMask(proxy_relit->visibility), *gt_new_shadow, gt_shadow,
                                                   maps.normal_world, tag_sun[tag], valid);
      }
    }
    views.push_back(std::move(v));
  }
  progress.Report("eval", 1.0);

  json report;
  report["format"] = "sunshift-eval/1";
  report["scene"] = scene.root;
  report["out"] = options.out_dir;
  report["valid_pixels"] = "proxy-covered, non-sky, unclipped input";
  report["relit_tags"] = json::array();
  for (const auto& [tag, dir] : tags) report["relit_tags"].push_back(tag);
  report["relit_sun_radiance"] = json::object();
  for (const auto& [tag, radiance] : tag_radiance)
    report["relit_sun_radiance"][tag] = radiance == SunRadiance::kFixed ? "fixed (the GT lamp keeps its colour)" : "atmosphere";
  report["relit_weights"] = relit_weights;
  const std::optional<Eigen::Vector3d> gt_color = ReadColor(gt_dir / "lighting.json", {"sun_color"});
  if (gt_color) {
    // Stage 4 has one estimate of L_sun: the method's is the proxy-only baseline's too.
    json& sun = report["sun_color"];
    sun["gt"] = {gt_color->x(), gt_color->y(), gt_color->z()};
    const std::optional<ColorError> error =
        estimated_color ? std::optional<ColorError>(CompareColors(*estimated_color, *gt_color)) : std::nullopt;
    for (const char* key : {"relative_error", "angle_deg"}) {
      const json value = error ? json(std::string(key) == "angle_deg" ? error->angle_deg : error->relative) : json(kMissing);
      sun[key] = {{"sunshift", value}, {"proxy_only", value}};
    }
    if (estimated_color) sun["estimate"] = {estimated_color->x(), estimated_color->y(), estimated_color->z()};
  }
  report["relit_casters"] = options.fused_casters ? "fused: one caster for all views" : "per view";
  if (!options.casters_from.empty()) report["relit_casters_from"] = caster_dir.string();
  if (fused_caster)
    report["caster_fusion"] = {{"triangles_in", fusion_counts.triangles_in},
                               {"triangles_removed", fusion_counts.triangles_removed},
                               {"lit_rays", fusion_counts.lit_rays},
                               {"source", fusion_source}};
  // Disagreement of the relit shadows between overlapping views (RelitViewAgreement); the GT new
  // visibility's own figure is the floor the measure reaches with perfect shadows (sampling noise,
  // penumbrae, the proxy's depth errors in the vertex-to-pixel match).
  json agreement = json::object();
  std::vector<const Image*> normals;
  for (const Image& n : view_normals) normals.push_back(&n);
  for (const auto& [tag, per_view] : relit_v) {
    const char* names[kRelitKinds] = {"sunshift", "proxy_only", "gt_new_visibility"};
    for (int kind = 0; kind < kRelitKinds; ++kind) {
      std::vector<const Image*> images;
      bool any = false;
      for (const auto& slots : per_view) {
        images.push_back(slots[kind] ? &*slots[kind] : nullptr);
        any = any || slots[kind].has_value();
      }
      if (!any) continue;
      const ViewAgreement a = RelitViewAgreement(seen_vertices, images, normals, tag_sun[tag]);
      agreement[tag][names[kind]] = a.Fraction();
      agreement[tag]["vertex_view_pairs"] = a.pairs;
    }
  }
  report["relit_view_disagreement"] = agreement;
  report["summary"] = Summarise(views);
  report["views"] = views;
  return report;
}

std::string FormatEvaluationTable(const json& report) {
  std::ostringstream out;
  const std::vector<std::string> methods = {"sunshift", "identity", "proxy_only", "gt_layers"};
  out << std::left << std::setw(34) << "figure (mean over views)";
  for (const std::string& m : methods) out << std::setw(12) << m;
  out << "\n";
  auto cell = [](const json& figure, const std::string& m) -> std::string {
    if (!figure.contains(m)) return "-";
    const json& value = figure[m];
    if (value.is_number()) {
      std::ostringstream s;
      s << std::fixed << std::setprecision(4) << value.get<double>();
      return s.str();
    }
    const std::string text = value.is_string() ? value.get<std::string>() : "-";
    return text.rfind("pending", 0) == 0 ? "pending" : text;
  };
  std::function<void(const json&, const std::string&)> walk = [&](const json& node, const std::string& prefix) {
    for (auto it = node.begin(); it != node.end(); ++it) {
      if (!it->is_object()) continue;
      const std::string name = prefix.empty() ? it.key() : prefix + " " + it.key();
      if (it->contains("identity")) {
        out << std::left << std::setw(34) << name;
        for (const std::string& m : methods) out << std::setw(12) << cell(*it, m);
        out << "\n";
      } else {
        walk(*it, name);
      }
    }
  };
  walk(report.at("summary"), "");
  if (report.contains("relit_view_disagreement"))
    for (const auto& [tag, a] : report["relit_view_disagreement"].items()) {
      // Columns: the method, -, proxy-only, and the GT new visibility's own (the measure's floor).
      json figure = {{"sunshift", a.value("sunshift", json("-"))},
                     {"proxy_only", a.value("proxy_only", json("-"))},
                     {"gt_layers", a.value("gt_new_visibility", json("-"))}};
      out << std::left << std::setw(34) << ("relit " + tag + " view_disagreement");
      for (const std::string& m : methods) out << std::setw(12) << cell(figure, m);
      out << "\n";
    }
  if (report.contains("sun_color"))
    for (const char* key : {"relative_error", "angle_deg"}) {
      out << std::left << std::setw(34) << (std::string("sun colour ") + key);
      for (const std::string& m : methods) out << std::setw(12) << cell(report["sun_color"][key], m);
      out << "\n";
    }
  return out.str();
}

}  // namespace sunshift
