// `sunshift relight OUT --sun-dir X Y Z | --time T [--tag T]`: opens what decompose wrote (the
// layers, out/lighting.json, the scene it names) and relights every view for a new sun into
// out/relit/<tag>/<view>.exr with an sRGB <view>.png preview and a relight.json report.
#pragma once

#include <Eigen/Core>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>

#include "core/progress.h"
#include "geometry/raytracer.h"
#include "intrinsic/layers.h"
#include "io/scene.h"
#include "relight/caster.h"
#include "relight/relighter.h"

namespace sunshift {

// out/lighting.json → the light the decomposition measured. Throws Error naming the file.
LightingModel ReadLightingModel(const std::string& lighting_json_path, std::string* scene_root = nullptr);

// out/layers/<name>.exr (or a baseline's) by channel name. Throws Error naming the file and what
// is wrong (size, missing channel); nullopt if the file does not exist.
std::optional<IntrinsicLayers> ReadLayersFile(const std::string& path, int width, int height);

// Where v' comes from.
enum class ShadowSource {
  // The method: stage 8's caster from the layers where the proxy's own shadow disagrees with the
  // photographed one (CasterWhereProxyDisagrees), plus the proxy triangles the view's lit rays do
  // not contradict, applied as a change to the layers' visibility, v' = clamp(v + V(ω') − V(ω)).
  kCaster,
  kProxy,   // shadow rays against the proxy alone (the proxy-only baseline)
};

// A view's relighter from a layers file (out/layers/<name>.exr or a baseline's) and the proxy.
// `shared_caster` (kCaster only): one caster for all views (BuildFusedCaster) instead of the
// view's own. `caster_layers_path` (kCaster only; empty: layers_path): the layers the view's
// caster and its shadow mask are built from. Throws Error if a layers file is missing or does not
// fit the view.
ViewRelighter MakeViewRelighter(const View& view, const Mesh& proxy_mesh, std::shared_ptr<const RayTracer> proxy,
                                const LightingModel& model, const std::string& layers_path,
                                ShadowSource shadows = ShadowSource::kCaster,
                                std::shared_ptr<const Mesh> shared_caster = nullptr,
                                const std::string& caster_layers_path = "");

// The fusion's options for `model` (its lit vote, LightingModel::fusion; the rest default).
FusionOptions FusionOptionsOf(const LightingModel& model);

// One caster for all views (issue 6 item 2): every view's relight caster rebuilt from
// layers_dir/<view>.exr and fused by FuseCasters (the views' lit rays carve the union).
std::shared_ptr<const Mesh> BuildFusedCaster(const Scene& scene, std::shared_ptr<const RayTracer> proxy,
                                             const LightingModel& model, const std::string& layers_dir,
                                             FusionCounts* counts = nullptr);

// The fused caster decompose stored (out/casters/fused.ply, ReadFusedCaster) when its stamp
// matches this scene, model and layers; else BuildFusedCaster. *source says which and why.
std::shared_ptr<const Mesh> LoadOrBuildFusedCaster(const Scene& scene, std::shared_ptr<const RayTracer> proxy,
                                                   const LightingModel& model, const std::string& out_dir,
                                                   FusionCounts* counts = nullptr, std::string* source = nullptr);

// An out folder opened for relighting: the scene (with its photos), the proxy's BVH, the model.
class RelightSession {
 public:
  // scene_dir: the scene folder; empty = the one out/lighting.json names.
  // fused_casters: relight every view with one caster for all views (LoadOrBuildFusedCaster:
  // decompose's out/casters/fused.ply, or fused from every view's layers when it is missing or
  // stale); false: each view's own caster.
  explicit RelightSession(const std::string& out_dir, const std::string& scene_dir = "",
                          const Progress& progress = Progress(), bool fused_casters = true);

  // The view's relighter: its layers from out/layers/<name>.exr, its geometry from the proxy.
  // Throws Error for an unknown name or missing layers.
  ViewRelighter MakeViewRelighter(const std::string& view_name) const;

  const Scene& scene() const { return scene_; }
  const LightingModel& model() const { return model_; }
  const std::string& out_dir() const { return out_dir_; }
  // Where the fused caster came from ("loaded casters/fused.ply" or "fused from the layers: why");
  // empty with per-view casters.
  const std::string& fused_caster_source() const { return fused_source_; }
  // The new sun from a time (ISO-8601 with offset) at the scene's latitude/longitude.
  Eigen::Vector3d SunFromTime(const std::string& time) const;

 private:
  std::string out_dir_;
  Scene scene_;
  LightingModel model_;
  std::shared_ptr<const RayTracer> proxy_;
  std::shared_ptr<const Mesh> fused_caster_;  // null: per-view casters
  std::string fused_source_;
};

struct RelightOptions {
  std::string out_dir;
  std::string scene_dir;                      // empty: from out/lighting.json
  std::optional<Eigen::Vector3d> sun_direction;
  std::optional<std::string> time;            // alternative to sun_direction
  std::string tag;                            // empty: "el<deg>_az<deg>" of the new sun
  SunRadiance sun_radiance = SunRadiance::kAtmosphere;
  bool previews = true;                       // also write <view>.png (sRGB)
  bool fused_casters = true;                  // one caster for all views (BuildFusedCaster)
};

// Relights every view; writes out/relit/<tag>/{<view>.exr,<view>.png,relight.json}; returns the
// report (relight.json).
nlohmann::json RelightViews(const RelightOptions& options, const Progress& progress = Progress());

// "el40.0_az145.0": elevation above the horizon and azimuth clockwise from +Y of the horizon frame.
std::string DefaultRelitTag(const LightingModel& model, const Eigen::Vector3d& sun);

}  // namespace sunshift
