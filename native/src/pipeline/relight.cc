#include "pipeline/relight.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <sstream>

#include "core/error.h"
#include "geometry/view_maps.h"
#include "io/atomic_file.h"
#include "io/image_io.h"
#include "lighting/gather.h"
#include "pipeline/casters.h"
#include "pipeline/refined_proxy.h"
#include "relight/caster.h"

namespace sunshift {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

constexpr double kPi = 3.14159265358979323846;

const json& Field(const json& doc, const std::vector<std::string>& keys, const std::string& path) {
  const json* node = &doc;
  std::string dotted;
  for (const std::string& key : keys) {
    dotted += (dotted.empty() ? "" : ".") + key;
    if (!node->is_object() || !node->contains(key)) throw Error(Format(path, ": missing '", dotted, "'"));
    node = &(*node)[key];
  }
  return *node;
}

Eigen::Vector3d Vector(const json& doc, const std::vector<std::string>& keys, const std::string& path) {
  const json& v = Field(doc, keys, path);
  if (!v.is_array() || v.size() != 3 || !v[0].is_number() || !v[1].is_number() || !v[2].is_number())
    throw Error(Format(path, ": '", keys.back(), "' must be an array of 3 numbers"));
  const Eigen::Vector3d out(v[0].get<double>(), v[1].get<double>(), v[2].get<double>());
  if (!out.allFinite()) throw Error(Format(path, ": '", keys.back(), "' is not finite"));
  return out;
}

json Vec(const Eigen::Vector3d& v) { return {v.x(), v.y(), v.z()}; }

// The scene folder decompose recorded; relative paths are taken relative to the working directory
// (older outputs) and then to the out folder's parent.
std::string ResolveScene(const std::string& recorded, const fs::path& out_dir) {
  std::error_code ec;
  const fs::path p(recorded);
  if (p.is_absolute() || fs::exists(p / "scene.json", ec)) return recorded;
  const fs::path beside = out_dir.parent_path() / p;
  if (fs::exists(beside / "scene.json", ec)) return beside.string();
  return recorded;
}

}  // namespace

LightingModel ReadLightingModel(const std::string& path, std::string* scene_root) {
  std::ifstream file(path);
  if (!file) throw Error(Format(path, ": not found (run `sunshift decompose` first)"));
  json doc;
  try {
    doc = json::parse(file);
  } catch (const json::parse_error& e) {
    throw Error(Format(path, ": invalid JSON: ", e.what()));
  }
  LightingModel model;
  model.sun_direction = Vector(doc, {"sun", "direction"}, path);
  model.sun_color = Vector(doc, {"sun", "color"}, path);
  if (!(model.sun_direction.norm() > 0)) throw Error(Format(path, ": 'sun.direction' is zero"));
  model.sun_direction.normalize();
  if ((model.sun_color.array() < 0).any()) throw Error(Format(path, ": 'sun.color' has a negative channel"));
  model.up = Vector(doc, {"main_plane", "normal"}, path);
  if (!(model.up.norm() > 0)) throw Error(Format(path, ": 'main_plane.normal' is zero"));
  model.up.normalize();
  const json& sky = Field(doc, {"sky"}, path);
  const bool perez = sky.value("model", std::string()) == "perez-preetham";
  const json t = sky.value("turbidity", json(nullptr));
  const json k = sky.value("scale", json(nullptr));
  if (perez && t.is_number() && k.is_array()) {
    model.sky_fitted = true;
    model.turbidity = t.get<double>();
    model.sky_scale = Vector(doc, {"sky", "scale"}, path);
    if (!(std::isfinite(model.turbidity) && model.turbidity >= 1.7 && model.turbidity <= 10.0))
      throw Error(Format(path, ": 'sky.turbidity' ", model.turbidity, " is outside [1.7, 10]"));
  }
  // Absent in outputs written before the normal filter: those used the raw normals (iterations 0).
  if (doc.contains("proxy_normals")) {
    const json& n = doc["proxy_normals"];
    if (!n.is_object() || !n.value("filter_iterations", json()).is_number_integer() ||
        !n.value("range_sigma_deg", json()).is_number() || !n.value("range_cutoff_deg", json()).is_number() ||
        !n.value("spatial_sigma_scale", json()).is_number() ||
        !n.value("tolerance_deg", json()).is_number())
      throw Error(Format(path, ": 'proxy_normals' needs integer filter_iterations and numeric range_sigma_deg, "
                               "range_cutoff_deg, spatial_sigma_scale and tolerance_deg"));
    model.proxy_normals.iterations = n["filter_iterations"].get<int>();
    model.proxy_normals.range_sigma_deg = n["range_sigma_deg"].get<double>();
    model.proxy_normals.range_cutoff_deg = n["range_cutoff_deg"].get<double>();
    model.proxy_normals.spatial_sigma_scale = n["spatial_sigma_scale"].get<double>();
    model.proxy_normals.tolerance_deg = n["tolerance_deg"].get<double>();
    if (model.proxy_normals.iterations < 0 || model.proxy_normals.iterations > 1000 ||
        !(model.proxy_normals.range_sigma_deg > 0 && model.proxy_normals.range_sigma_deg < 180) ||
        !(model.proxy_normals.range_cutoff_deg > 0 && model.proxy_normals.range_cutoff_deg <= 180) ||
        !(model.proxy_normals.spatial_sigma_scale > 0) || !(model.proxy_normals.tolerance_deg >= 0))
      throw Error(Format(path, ": 'proxy_normals' out of range (filter_iterations 0-1000, range_sigma_deg in "
                               "(0, 180), range_cutoff_deg in (0, 180], spatial_sigma_scale > 0, tolerance_deg >= 0)"));
  }
  // The fusion's lit vote decompose ran (casters.fused.lit_vote); absent in outputs written before
  // it existed (before session 8): the threshold vote, which made them (the default since session 9
  // is kNarrow).
  model.fusion = FusionOptions();
  model.fusion.lit_vote = LitVote::kThreshold;
  const json* fused = doc.contains("casters") && doc["casters"].is_object() && doc["casters"].contains("fused")
                          ? &doc["casters"]["fused"]
                          : nullptr;
  if (fused && fused->is_object() && fused->contains("lit_vote")) {
    const json& vote = (*fused)["lit_vote"];
    if (vote != "threshold" && vote != "continuous" && vote != "narrow")
      throw Error(Format(path, ": 'casters.fused.lit_vote' must be \"threshold\", \"continuous\" or \"narrow\", got ",
                         vote.dump()));
    model.fusion.lit_vote = vote == "continuous" ? LitVote::kContinuous
                            : vote == "narrow"   ? LitVote::kNarrow
                                                 : LitVote::kThreshold;
    // kNarrow's parameters (casters.fused.narrow_vote; absent: the defaults).
    if (model.fusion.lit_vote == LitVote::kNarrow && fused->contains("narrow_vote")) {
      const json& n = (*fused)["narrow_vote"];
      const auto number = [&](const char* key, double* value) {
        if (!n.is_object() || !n.contains(key)) return;
        if (!n[key].is_number()) throw Error(Format(path, ": 'casters.fused.narrow_vote.", key, "' must be a number"));
        *value = n[key].get<double>();
      };
      number("v_ramp", &model.fusion.narrow_v_ramp);
      number("cluster_ramp", &model.fusion.narrow_cluster_ramp);
      number("max_lit", &model.fusion.narrow_max_lit);
      if (!n.is_object() || !NarrowVoteValid(model.fusion))
        throw Error(Format(path, ": 'casters.fused.narrow_vote' must be an object with v_ramp and cluster_ramp in "
                                 "[0, 1] and max_lit >= 0, got ", n.dump()));
    }
  }
  if (scene_root) *scene_root = Field(doc, {"scene"}, path).get<std::string>();
  return model;
}

std::optional<IntrinsicLayers> ReadLayersFile(const std::string& path, int w, int h) {
  std::error_code ec;
  if (!fs::exists(path, ec)) return std::nullopt;
  std::vector<std::string> names;
  const Image all = ReadImageChannels(path, &names);
  if (all.width() != w || all.height() != h)
    throw Error(Format(path, ": layers are ", all.width(), "x", all.height(), ", expected ", w, "x", h));
  auto extract = [&](const std::string& layer, int channels) {
    Image out(w, h, channels);
    static const char* kRgb[] = {"R", "G", "B"};
    for (int c = 0; c < channels; ++c) {
      const std::string name = channels == 1 ? layer + ".V" : layer + "." + kRgb[c];
      const auto it = std::find(names.begin(), names.end(), name);
      if (it == names.end()) throw Error(Format(path, ": missing channel '", name, "'"));
      const int source = static_cast<int>(it - names.begin());
      for (size_t p = 0; p < out.pixel_count(); ++p) {
        const float value = all.values()[p * all.channels() + source];
        out.values()[p * channels + c] = std::isfinite(value) ? value : 0.0f;  // never propagate NaN
      }
    }
    return out;
  };
  IntrinsicLayers layers;
  layers.reflectance = extract("reflectance", 3);
  layers.sun_shading = extract("sun_shading", 3);
  layers.sky_shading = extract("sky_shading", 3);
  layers.indirect_shading = extract("indirect_shading", 3);
  layers.visibility = extract("visibility", 1);
  layers.shadow_label = extract("shadow_label", 1);
  return layers;
}

RelightSession::RelightSession(const std::string& out_dir, const std::string& scene_dir, const Progress& progress,
                               bool fused_casters)
    : out_dir_(out_dir) {
  std::error_code ec;
  if (!fs::is_directory(out_dir, ec)) throw Error(Format(out_dir, ": output folder not found"));
  std::string recorded;
  model_ = ReadLightingModel((fs::path(out_dir) / "lighting.json").string(), &recorded);
  const std::string root = scene_dir.empty() ? ResolveScene(recorded, fs::path(out_dir)) : scene_dir;
  scene_ = LoadScene(root, {}, progress);
  UseRecordedProxy(&scene_, out_dir);  // decompose --refine-proxy's mesh, where it ran
  proxy_ = std::make_shared<const RayTracer>(scene_.proxy);
  if (fused_casters) fused_caster_ = LoadOrBuildFusedCaster(scene_, proxy_, model_, out_dir, nullptr, &fused_source_);
}

namespace {

// The pixels' points and normals, as decompose computed them (interpolated vertex normals).
std::shared_ptr<PixelLighting> ViewGeometry(const View& view, const Mesh& proxy_mesh, const RayTracer& proxy,
                                            const LightingModel& model) {
  const ViewMaps maps = RenderViewMaps(proxy, view.camera);
  VertexIrradiance no_irradiance;
  no_irradiance.sky_shading = Points3f::Zero(proxy_mesh.vertices.rows(), 3);
  no_irradiance.indirect_shading = no_irradiance.sky_shading;
  return std::make_shared<PixelLighting>(
      SplatVertexLighting(proxy, view.camera, maps, VertexNormals(proxy_mesh, model.proxy_normals), no_irradiance,
                          model.sun_direction));
}

// Stage 8's caster, rebuilt from the layers exactly as decompose built out/casters/<view>.ply,
// less the sheet triangles the proxy replaces (RelightSheet).
ViewCaster RelightCaster(const View& view, const PixelLighting& geometry, const IntrinsicLayers& layers,
                         const RayTracer& proxy, const LightingModel& model) {
  return RelightSheet(BuildCasterFromLayers(view, geometry, layers, proxy, model.sun_direction, model.up), geometry,
                      proxy, model.sun_direction);
}

}  // namespace

ViewRelighter MakeViewRelighter(const View& view, const Mesh& proxy_mesh, std::shared_ptr<const RayTracer> proxy,
                                const LightingModel& model, const std::string& layers_path, ShadowSource shadows,
                                std::shared_ptr<const Mesh> shared_caster, const std::string& caster_layers_path) {
  const int w = view.camera.width(), h = view.camera.height();
  if (view.image.rgb.width() != w || view.image.rgb.height() != h)
    throw InternalError("MakeViewRelighter needs the view's photo loaded");
  std::optional<IntrinsicLayers> layers = ReadLayersFile(layers_path, w, h);
  if (!layers) throw Error(Format(layers_path, ": not found (run `sunshift decompose` first)"));
  const std::shared_ptr<PixelLighting> geometry = ViewGeometry(view, proxy_mesh, *proxy, model);

  VisibilityFunction visibility;
  if (shadows == ShadowSource::kCaster) {
    // The shadow geometry: the sheet where the proxy disagrees with the photographed shadow (or the
    // fused sheet of all views), plus the proxy triangles the view's lit rays do not contradict.
    std::optional<IntrinsicLayers> caster_layers;
    if (!caster_layers_path.empty() && caster_layers_path != layers_path) {
      caster_layers = ReadLayersFile(caster_layers_path, w, h);
      if (!caster_layers) throw Error(Format(caster_layers_path, ": not found (run `sunshift decompose` first)"));
    }
    const ViewCaster caster =
        RelightCaster(view, *geometry, caster_layers ? *caster_layers : *layers, *proxy, model);
    auto shadow = std::make_shared<NewSunVisibility>(view.camera, *geometry, *proxy,
                                                     shared_caster ? *shared_caster : caster.mesh, caster.shadow_mask,
                                                     model.sun_direction, model.up);
    // Delta visibility: v' = clamp(v + V(ω') − V(ω)), v the layers' visibility, V the caster's (and
    // the proxy's) shadow. Where the shadow geometry does not change, the layers' own penumbra and
    // the shadows the caster does not hold (removed small clusters) stay as decomposed; where it
    // moves, v' follows it; at ω' = ω, v' = v and the photo comes back exactly.
    shadow->SetPhotographedVisibility(layers->visibility, model.sun_direction);
    // Blended with the proxy's own shadow as the sun turns in azimuth (CasterWeight): the sheet
    // is exact near ω and for elevation moves; the proxy's 3-D shape extrapolates better.
    shadow->BlendWithProxy(proxy);
    std::shared_ptr<const NewSunVisibility> fixed = shadow;
    visibility = [fixed](const Eigen::Vector3d& sun, Image* v, NewSunStats* stats) { fixed->Compute(sun, v, stats); };
  } else {
    visibility = [proxy, geometry](const Eigen::Vector3d& sun, Image* v, NewSunStats*) {
      Image cosine;
      ProxySunVisibility(*proxy, *geometry, sun, PixelLightingOptions().ray_offset, v, &cosine);
    };
  }
  RelightViewInputs inputs{view.name, view.camera, view.image.rgb, std::move(*layers), geometry->covered,
                           geometry->normal_world};
  return ViewRelighter(std::move(inputs), model, std::move(visibility));
}

FusionOptions FusionOptionsOf(const LightingModel& model) {
  return model.fusion;
}

std::shared_ptr<const Mesh> BuildFusedCaster(const Scene& scene, std::shared_ptr<const RayTracer> proxy,
                                             const LightingModel& model, const std::string& layers_dir,
                                             FusionCounts* counts) {
  std::vector<std::shared_ptr<PixelLighting>> geometry;
  std::vector<ViewCaster> casters;
  std::vector<Image> visibility;  // per view, the layers' v_sun (the fusion's lit vote)
  for (const View& view : scene.views) {
    const std::string path = (fs::path(layers_dir) / (view.name + ".exr")).string();
    const std::optional<IntrinsicLayers> layers = ReadLayersFile(path, view.camera.width(), view.camera.height());
    if (!layers) throw Error(Format(path, ": not found (run `sunshift decompose` first)"));
    geometry.push_back(ViewGeometry(view, scene.proxy, *proxy, model));
    casters.push_back(RelightCaster(view, *geometry.back(), *layers, *proxy, model));
    visibility.push_back(layers->visibility);
  }
  std::vector<const ViewCaster*> pointers;
  std::vector<FusionView> views;
  for (size_t k = 0; k < casters.size(); ++k) {
    pointers.push_back(&casters[k]);
    views.push_back(FusionViewOf(*geometry[k], casters[k], visibility[k], scene.views[k].camera));
  }
  return std::make_shared<const Mesh>(
      FuseCasters(pointers, views, *proxy, model.sun_direction, model.up, FusionOptionsOf(model), counts));
}

std::shared_ptr<const Mesh> LoadOrBuildFusedCaster(const Scene& scene, std::shared_ptr<const RayTracer> proxy,
                                                   const LightingModel& model, const std::string& out_dir,
                                                   FusionCounts* counts, std::string* source) {
  const std::string layers_dir = (fs::path(out_dir) / "layers").string();
  std::string why_not;
  std::shared_ptr<const Mesh> stored = ReadFusedCaster(
      out_dir,
      FusedCasterFingerprint(scene, model.sun_direction, model.up, CurrentLayersFingerprints(scene, out_dir),
                             FusionOptionsOf(model)),
      counts, &why_not);
  if (stored) {
    if (source) *source = "loaded casters/fused.ply";
    return stored;
  }
  if (source) *source = "fused from the layers: " + why_not;
  return BuildFusedCaster(scene, proxy, model, layers_dir, counts);
}

ViewRelighter RelightSession::MakeViewRelighter(const std::string& view_name) const {
  const auto it = std::find_if(scene_.views.begin(), scene_.views.end(),
                               [&](const View& v) { return v.name == view_name; });
  if (it == scene_.views.end()) throw Error(Format(scene_.root, ": no view named '", view_name, "'"));
  return sunshift::MakeViewRelighter(*it, scene_.proxy, proxy_, model_,
                                     (fs::path(out_dir_) / "layers" / (it->name + ".exr")).string(),
                                     ShadowSource::kCaster, fused_caster_);
}

Eigen::Vector3d RelightSession::SunFromTime(const std::string& time) const {
  if (scene_.sun.kind != SunSpec::Kind::kSolarPosition)
    throw Error(Format(scene_.root, "/scene.json: relight --time needs the sun given as latitude/longitude/time "
                                    "in scene.json; use --sun-dir instead"));
  SunSpec spec = scene_.sun;
  spec.time = time;
  return ResolveSunDirection(spec, scene_.up, "relight --time");
}

std::string DefaultRelitTag(const LightingModel& model, const Eigen::Vector3d& sun) {
  const Eigen::Vector3d up = model.up.normalized();
  // Azimuth clockwise from the horizon frame's "north" (+Y projected), as the generator counts it.
  Eigen::Vector3d north = Eigen::Vector3d::UnitY() - Eigen::Vector3d::UnitY().dot(up) * up;
  if (north.norm() < 1e-6) north = up.unitOrthogonal();
  north.normalize();
  const Eigen::Vector3d east = north.cross(up);
  const Eigen::Vector3d s = sun.normalized();
  const double elevation = std::asin(std::clamp(s.dot(up), -1.0, 1.0)) * 180.0 / kPi;
  double azimuth = std::atan2(s.dot(east), s.dot(north)) * 180.0 / kPi;
  if (azimuth < 0) azimuth += 360.0;
  std::ostringstream tag;
  tag << std::fixed << std::setprecision(1) << "el" << elevation << "_az" << azimuth;
  return tag.str();
}

json RelightViews(const RelightOptions& options, const Progress& progress) {
  const auto start = std::chrono::steady_clock::now();
  const RelightSession session(options.out_dir, options.scene_dir, progress, options.fused_casters);
  Eigen::Vector3d sun;
  if (options.sun_direction) {
    sun = *options.sun_direction;
  } else if (options.time) {
    sun = session.SunFromTime(*options.time);
  } else {
    throw Error("relight: give the new sun as a direction or a time");
  }
  if (!sun.allFinite() || !(sun.norm() > 0)) throw Error("relight: the sun direction must be a non-zero, finite vector");
  sun.normalize();
  const double elevation = SunElevation(session.model(), sun);
  if (!(elevation > 0.0))
    throw Error(Format("relight: the new sun is ", elevation * 180.0 / kPi, "° above the horizon (",
                       sun.x(), ", ", sun.y(), ", ", sun.z(), "); it must be above it"));
  const std::string tag = options.tag.empty() ? DefaultRelitTag(session.model(), sun) : options.tag;
  if (tag.find('/') != std::string::npos || tag.find('\\') != std::string::npos || tag == "." || tag == "..")
    throw Error(Format("relight: tag '", tag, "' must be a plain folder name"));
  const fs::path folder = fs::path(options.out_dir) / "relit" / tag;
  fs::create_directories(folder);

  json views = json::array();
  std::string weights_why;
  RelightWeights weights;
  double relight_s = 0;
  const auto& scene_views = session.scene().views;
  for (size_t k = 0; k < scene_views.size(); ++k) {
    progress.Report("relight", static_cast<double>(k) / scene_views.size());
    const ViewRelighter relighter = session.MakeViewRelighter(scene_views[k].name);
    const auto t0 = std::chrono::steady_clock::now();
    const RelightResult result = relighter.Relight(sun, options.sun_radiance);
    relight_s += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    WriteImage((folder / (relighter.name() + ".exr")).string(), result.radiance, {}, false);
    if (options.previews) WritePreviewPng((folder / (relighter.name() + ".png")).string(), result.radiance);
    weights = result.weights;
    weights_why = result.weights_why;
    views.push_back({{"name", relighter.name()},
                     {"shadow_fraction", result.shadow_fraction},
                     {"sky_pixels_recoloured", result.sky_pixels},
                     {"visibility", options.fused_casters
                                        ? "fused caster of all views (" + session.fused_caster_source() +
                                              ") + the proxy triangles the view does not contradict"
                                        : "stage 8 caster where the proxy disagrees + the proxy triangles the view does "
                                          "not contradict"}});
  }
  progress.Report("relight", 1.0);
  json report;
  report["format"] = "sunshift-relight/1";
  report["tag"] = tag;
  report["sun"] = {{"direction", Vec(sun)},
                   {"elevation_deg", elevation * 180.0 / kPi},
                   {"photographed_direction", Vec(session.model().sun_direction)},
                   {"radiance_model", options.sun_radiance == SunRadiance::kAtmosphere ? "atmosphere" : "fixed"},
                   // v' = α·caster + (1 − α)·proxy (CasterWeight: the azimuth the sun turned by).
                   {"caster_weight", CasterWeight(session.model().sun_direction, sun, session.model().up)}};
  if (options.time) report["sun"]["time"] = *options.time;
  report["weights"] = {{"sun", Vec(weights.sun)}, {"sky", Vec(weights.sky)}, {"indirect", Vec(weights.indirect)},
                       {"why", weights_why}};
  report["views"] = views;
  report["timings"] = {{"relight_s", relight_s},
                       {"total_s", std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count()}};
  WriteTextAtomically((folder / "relight.json").string(), report.dump(2) + "\n");
  return report;
}

}  // namespace sunshift
