#include "pipeline/decompose.h"

#include <chrono>
#include <cmath>
#include <filesystem>

#include "core/color.h"
#include "core/error.h"
#include "geometry/raytracer.h"
#include "geometry/view_maps.h"
#include "io/atomic_file.h"
#include "io/image_io.h"
#include "io/mesh_io.h"
#include "pipeline/casters.h"
#include "pipeline/refined_proxy.h"

namespace sunshift {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

// Without a stage-4 estimate (sun colour given), the proxy's cast shadow stands in for the
// confident shadow when deciding whether a view needs labelling.
size_t ProxyCastShadowPixels(const PixelLighting& lighting) {
  size_t count = 0;
  for (size_t p = 0; p < lighting.covered.pixel_count(); ++p)
    count += lighting.covered.values()[p] && lighting.sun_cosine.values()[p] > 0.0f && lighting.visibility.values()[p] < 0.5f;
  return count;
}

json Vec(const Eigen::Vector3d& v) { return {v.x(), v.y(), v.z()}; }
json Number(double v) { return std::isfinite(v) ? json(v) : json(nullptr); }  // never NaN in JSON

class StageTimer {
 public:
  double Lap() {
    const auto now = std::chrono::steady_clock::now();
    const double seconds = std::chrono::duration<double>(now - last_).count();
    last_ = now;
    return seconds;
  }

 private:
  std::chrono::steady_clock::time_point last_ = std::chrono::steady_clock::now();
};

// The coloured proxy for display: medians scaled so the 99th-percentile luminance is white,
// sRGB-encoded (PLY viewers show vertex colours as sRGB bytes).
Mesh ColoredProxy(const Mesh& proxy, const VertexRadiance& gathered, double* white) {
  std::vector<float> luminance;
  for (Eigen::Index v = 0; v < proxy.vertices.rows(); ++v)
    if (gathered.view_count[static_cast<size_t>(v)] > 0)
      luminance.push_back(gathered.median_radiance.row(v).dot(Eigen::RowVector3f(0.2126f, 0.7152f, 0.0722f)));
  *white = 1.0;
  if (!luminance.empty()) {
    const size_t k = std::min(luminance.size() - 1, static_cast<size_t>(0.99 * luminance.size()));
    std::nth_element(luminance.begin(), luminance.begin() + k, luminance.end());
    *white = std::max(1e-6f, luminance[k]);
  }
  Mesh colored = proxy;
  colored.colors.resize(proxy.vertices.rows(), 3);
  for (Eigen::Index v = 0; v < proxy.vertices.rows(); ++v)
    for (int c = 0; c < 3; ++c)
      colored.colors(v, c) = LinearToSrgb(static_cast<float>(gathered.median_radiance(v, c) / *white));
  return colored;
}

// Stages 1-4, which a second pass of stages 5-7 does not repeat.
struct EarlyStages {
  std::vector<ViewMaps> maps;
  VertexRadiance gathered;
  MainPlane plane;
  EnvironmentMap env;
  VertexIrradiance irradiance;
  std::vector<PixelLighting> pixels;
  json sun_report;
  Eigen::Vector3d sun_color;
  std::vector<size_t> confident_shadow;  // per view, when stage 4 ran
  json timings;
};

EarlyStages RunEarlyStages(const Scene& scene, const DecomposeOptions& options, const RayTracer& tracer,
                           const Progress& progress) {
  StageTimer timer;
  EarlyStages early;
  json& timings = early.timings;

  // Stage 1: gather.
  std::vector<ViewMaps>& maps = early.maps;
  for (const View& view : scene.views) maps.push_back(RenderViewMaps(tracer, view.camera, progress));
  early.gathered = GatherVertexRadiance(scene.proxy, scene.views, maps, options.gather, progress);
  timings["gather_s"] = timer.Lap();
  const VertexRadiance& gathered = early.gathered;

  // Stage 2: environment map, above the proxy's main plane.
  early.plane = FindMainPlane(scene.proxy, scene.up, options.main_plane);
  early.env = BuildEnvironmentMap(scene.views, maps, scene.sun_direction, early.plane.normal, options.environment,
                                  progress);
  timings["environment_s"] = timer.Lap();

  // Stage 3: per-vertex irradiance and proxy visibility; then per pixel.
  early.irradiance = ComputeVertexIrradiance(tracer, gathered.normals, gathered.median_radiance, gathered.view_count,
                                             early.env, scene.sun_direction, options.irradiance, progress);
  std::vector<PixelLighting>& pixels = early.pixels;
  for (size_t k = 0; k < scene.views.size(); ++k)
    pixels.push_back(SplatVertexLighting(tracer, scene.views[k].camera, maps[k], gathered.normals, early.irradiance,
                                         scene.sun_direction, options.pixels));
  timings["irradiance_s"] = timer.Lap();

  // Stage 4: sun colour (skipped when scene.json gives it).
  json& sun_report = early.sun_report;
  Eigen::Vector3d& sun_color = early.sun_color;
  std::vector<size_t>& confident_shadow = early.confident_shadow;
  if (scene.sun.color) {
    sun_color = *scene.sun.color;
    sun_report = {{"source", "scene.json"}};
  } else {
    std::vector<SunColorView> inputs;
    for (size_t k = 0; k < scene.views.size(); ++k)
      inputs.push_back({&scene.views[k].image.rgb, &scene.views[k].image.valid, &maps[k], &pixels[k]});
    const SunColorEstimate estimate = EstimateSunColor(inputs, options.sun_color);
    confident_shadow = estimate.confident_shadow_pixels;
    if (estimate.pairs == 0)
      throw Error(Format(scene.root, ": cannot estimate the sun colour: ", estimate.message,
                         ". The photos need visible cast-shadow boundaries; or give \"color\": [r, g, b] in "
                         "scene.json's \"sun\""));
    sun_color = estimate.color;
    json kmeans_per_view = json::array();
    for (const KMeansReport& k : estimate.kmeans_per_view)
      kmeans_per_view.push_back({{"values", k.values}, {"iterations", k.iterations}, {"converged", k.converged},
                                 {"last_move", k.last_move}, {"rms_residual", k.rms_residual}});
    sun_report = {{"source", "estimated (eq. 3.5, thesis 3.3)"},
                  {"pairs", estimate.pairs},
                  {"pairs_per_view", estimate.pairs_per_view},
                  {"confident_shadow_pixels", estimate.confident_shadow_pixels},
                  {"spread_mad_relative", Vec(estimate.spread)},
                  {"reliable", estimate.ok},
                  {"message", estimate.message},
                  {"kmeans", {{"clusters", options.sun_color.clusters},
                              {"tolerance", options.sun_color.kmeans_tolerance},
                              {"max_iterations", options.sun_color.kmeans_max_iterations},
                              {"per_view", kmeans_per_view}}}};
  }
  timings["sun_color_s"] = timer.Lap();
  return early;
}

// Stages 5-8 and the outputs. `evidence_in`: per view, the stage-5 prior evidence of a second pass
// (OtherViewsShadowEvidence of a first pass), or null. With `evidence_out`, a first pass: stages
// 5-7 and the final-v vote, then the evidence for the second pass is left there and nothing is
// written (returns an empty report). Without it, the layers, baselines, envmap and casters are
// written and the lighting.json report is returned; Decompose writes it, once.
json RunLateStages(const Scene& scene, const DecomposeOptions& options, const RayTracer& tracer,
                   const EarlyStages& early, const std::vector<Image>* evidence_in, std::vector<Image>* evidence_out,
                   const Progress& progress) {
  const fs::path out(options.out_dir);
  StageTimer timer;
  json timings = early.timings;
  const std::vector<ViewMaps>& maps = early.maps;
  const VertexRadiance& gathered = early.gathered;
  const MainPlane& plane = early.plane;
  const EnvironmentMap& env = early.env;
  const VertexIrradiance& irradiance = early.irradiance;
  const std::vector<PixelLighting>& pixels = early.pixels;
  const json& sun_report = early.sun_report;
  const Eigen::Vector3d& sun_color = early.sun_color;
  const std::vector<size_t>& confident_shadow = early.confident_shadow;

  // Stage 5: shadow labels per view; the layers take the labels' visibility. The proxy-only
  // layers are written beside them as the baseline later stages are measured against.
  json views_report = json::array();
  double labels_s = 0, layers_s = 0, thin_s = 0, window_s = 0;
  StageTimer labels_timer;
  std::vector<ViewShadowLabels> all_labels(scene.views.size());
  for (size_t k = 0; k < scene.views.size(); ++k) {
    progress.Report("shadow labels", static_cast<double>(k) / scene.views.size());
    if (options.label_shadows) {
      all_labels[k] = LabelViewShadows(scene.views[k], pixels[k], gathered.view_samples[k], irradiance, sun_color,
                                       confident_shadow.empty() ? ProxyCastShadowPixels(pixels[k]) : confident_shadow[k],
                                       options.shadow_labels, evidence_in ? &(*evidence_in)[k] : nullptr);
    } else {
      all_labels[k].why = "skipped: --no-label-shadows; visibility from the proxy";
    }
  }
  // Multi-view fusion: every view relabelled with the other views' votes at its vertices.
  if (options.label_shadows && options.fuse_views && scene.views.size() > 1) {
    std::vector<Image> first;
    std::vector<const PixelLighting*> lighting;
    for (size_t k = 0; k < scene.views.size(); ++k) {
      first.push_back(all_labels[k].pixel_labels);
      lighting.push_back(&pixels[k]);
    }
    const std::vector<Image> fused = FuseLabelsAcrossViews(gathered.view_samples, first, lighting,
                                                           static_cast<int>(scene.proxy.vertex_count()));
    for (size_t k = 0; k < scene.views.size(); ++k)
      if (all_labels[k].ran)
        all_labels[k] = LabelViewShadows(scene.views[k], pixels[k], gathered.view_samples[k], irradiance, sun_color,
                                         confident_shadow.empty() ? ProxyCastShadowPixels(pixels[k]) : confident_shadow[k],
                                         options.shadow_labels, &fused[k]);
  }
  // Multi-view vote at pixel density (intrinsic/multiview_vote.h): at each pixel's proxy point, the
  // labels of the other views that see it with the same radiance and its own; the majority decides.
  std::vector<MultiViewVoteViewResult> votes(scene.views.size());
  std::string vote_message = "off";
  if (options.label_shadows && options.vote_views && scene.views.size() > 1) {
    std::vector<MultiViewVoteView> inputs(scene.views.size());
    for (size_t k = 0; k < scene.views.size(); ++k)
      inputs[k] = {&scene.views[k].camera, &scene.views[k].image.rgb, &scene.views[k].image.valid, &maps[k],
                   &all_labels[k].pixel_labels};
    MultiViewVoteResult voted = VoteLabelsAcrossViews(scene.proxy, inputs, options.multiview_vote);
    for (size_t k = 0; k < scene.views.size(); ++k)
      if (all_labels[k].ran) all_labels[k].pixel_labels = voted.views[k].labels;
    votes = std::move(voted.views);
    vote_message = voted.message;
  }
  labels_s = labels_timer.Lap();
  std::vector<IntrinsicLayers> final_layers(scene.views.size());  // written after the final-v vote
  for (size_t k = 0; k < scene.views.size(); ++k) {
    progress.Report("layers", static_cast<double>(k) / scene.views.size());
    StageTimer view_timer;
    const View& view = scene.views[k];
    const ViewShadowLabels& labels = all_labels[k];
    // Stage 6: penumbra matte from the binary visibility, shadings to pixels, R = I / S.
    PixelLayersResult layers = ComputePixelLayers(view, pixels[k], labels.pixel_labels, gathered.view_samples[k],
                                                        irradiance, sun_color, options.pixel_layers);
    // S_env on the boundary band gathered per pixel (the dip next to casters), then stage 7.
    BandEnvResult band_env;
    if (options.band_env.enabled)
      band_env = GatherBandEnvShading(tracer, view.image.rgb, pixels[k], gathered.median_radiance, gathered.view_count,
                                      env, options.irradiance, k, options.band_env, &layers.layers);
    // Stage 7: S_env from same-reflectance pairs across the boundaries, penumbra re-solved.
    RefinementResult refined;
    if (options.refine) refined = RefineLayers(view.image.rgb, pixels[k].covered, &layers.layers, options.refinement);
    // The lit gaps of a slat lattice's shadow: stage 7's fit uncapped where it alternates.
    LatticeLiftResult lattice;
    if (options.refine) lattice = LiftLatticeShadowCap(view.image.rgb, pixels[k].covered, refined.shadow_fit,
                                                       options.lattice, &layers.layers);
    // Thin partial cast shadows the labels miss, by their colour (intrinsic/thin_shadows.h).
    ThinShadowResult thin;
    if (options.thin_shadows) {
      StageTimer thin_timer;
      thin = DetectThinShadows(view.image.rgb, view.image.valid, pixels[k], &layers.layers, options.thin);
      thin_s += thin_timer.Lap();
    }
    // Window-reveal shadows on the back faces the proxy closes (intrinsic/window_shadows.h).
    WindowShadowResult windows;
    if (options.window_shadows.enabled) {
      StageTimer window_timer;
      windows = DetectWindowShadows(view.image.rgb, view.image.valid, pixels[k], &layers.layers, options.window_shadows);
      window_s += window_timer.Lap();
    }
    layers_s += view_timer.Lap();
    const std::string name = view.name + ".exr";
    final_layers[k] = std::move(layers.layers);
    if (!evidence_out)
      WriteImage((out / "baselines" / "proxy_only" / name).string(), PackLayers(ProxyOnlyLayers(view, pixels[k], sun_color)),
                 LayerChannelNames(), false);
    json entry = {{"name", view.name}, {"shadow_labels", {{"ran", labels.ran}, {"why", labels.why}}}};
    if (labels.ran)
      entry["shadow_labels"].update({{"segments", labels.segments}, {"samples", labels.samples},
                                     {"energy", labels.labelling.energy},
                                     {"unary_decided", labels.labelling.unary_decided},
                                     {"unlabelled_segments", labels.labelling.unlabelled},
                                     {"strong_edges", labels.labelling.strong_edges},
                                     {"weak_edges", labels.labelling.weak_edges}});
    if (options.vote_views && labels.ran)
      entry["multiview_vote"] = {{"voted", votes[k].voted}, {"to_shadow", votes[k].to_shadow},
                                 {"to_light", votes[k].to_light}, {"consistent_voters", votes[k].consistent_voters}};
    entry["layers"] = {{"band_pixels", layers.band_pixels},
                       {"matte_iterations", layers.matte.iterations},
                       {"matte_residual", Number(layers.matte.relative_residual)},
                       // null when no matte was solved (no boundary, or every pixel in the band)
                       {"matte_converged", layers.matte.alpha.empty() ? json(nullptr) : json(layers.matte.converged)},
                       {"shading_constraints", layers.constrained_pixels},
                       {"message", layers.message}};
    entry["band_env"] = {{"ran", options.band_env.enabled}, {"pixels", band_env.pixels},
                         {"message", options.band_env.enabled ? band_env.message : "skipped"}};
    entry["refinement"] = {{"ran", options.refine}, {"pairs", refined.pairs}, {"rejected", refined.rejected},
                           {"penumbra_pixels", refined.penumbra_pixels},
                           {"shadow_pixels_resolved", refined.shadow_pixels_resolved}, {"env_rounds", refined.env.rounds},
                           {"env_residual", Number(refined.env.relative_residual)},
                           {"message", options.refine ? refined.message : "skipped"}};
    entry["lattice"] = {{"ran", options.refine && options.lattice.enabled}, {"lifted", lattice.lifted},
                        {"message", options.refine ? lattice.message : "skipped (needs stage 7)"}};
    entry["thin_shadows"] = {{"ran", options.thin_shadows}, {"candidates", thin.candidates}, {"found", thin.found},
                             {"message", options.thin_shadows ? thin.message : "skipped"}};
    entry["window_shadows"] = {{"ran", options.window_shadows.enabled}, {"windows", windows.windows},
                               {"used", windows.used}, {"to_shadow", windows.to_shadow}, {"to_light", windows.to_light},
                               {"message", options.window_shadows.enabled ? windows.message : "skipped"}};
    views_report.push_back(entry);
  }
  // The multi-view vote again on the final v (intrinsic/multiview_vote.h), then the layers written.
  std::string final_vote_message = "off";
  StageTimer final_vote_timer;
  if (options.label_shadows && options.vote_final_v && scene.views.size() > 1) {
    std::vector<MultiViewVoteView> inputs(scene.views.size());
    const Image none;
    for (size_t k = 0; k < scene.views.size(); ++k)
      inputs[k] = {&scene.views[k].camera, &scene.views[k].image.rgb, &scene.views[k].image.valid, &maps[k],
                   all_labels[k].ran ? &final_layers[k].visibility : &none};
    const MultiViewVoteResult voted = VoteFinalVisibilityAcrossViews(scene.proxy, inputs, options.final_v_vote);
    for (size_t k = 0; k < scene.views.size(); ++k) {
      if (!all_labels[k].ran) continue;
      const int changed = ApplyVotedVisibility(scene.views[k].image.rgb, voted.views[k].labels, &final_layers[k]);
      views_report[k]["final_v_vote"] = {{"voted", voted.views[k].voted}, {"to_shadow", voted.views[k].to_shadow},
                                         {"to_light", voted.views[k].to_light}, {"changed", changed},
                                         {"consistent_voters", voted.views[k].consistent_voters}};
    }
    final_vote_message = voted.message;
  }
  if (evidence_out) {  // a second pass's stage-5 evidence: the other views' final v (or the oracle's)
    std::vector<MultiViewVoteView> inputs(scene.views.size());
    const Image none;
    for (size_t k = 0; k < scene.views.size(); ++k)
      inputs[k] = {&scene.views[k].camera, &scene.views[k].image.rgb, &scene.views[k].image.valid, &maps[k],
                   !all_labels[k].ran                       ? &none
                   : options.second_pass_voter_v.empty() ? &final_layers[k].visibility
                                                         : &options.second_pass_voter_v[k]};
    *evidence_out = OtherViewsShadowEvidence(scene.proxy, inputs, options.final_v_vote);
    return json();
  }
  const double final_vote_s = final_vote_timer.Lap();
  for (size_t k = 0; k < scene.views.size(); ++k)
    WriteImage((out / "layers" / (scene.views[k].name + ".exr")).string(), PackLayers(final_layers[k]),
               LayerChannelNames(), false);
  progress.Report("layers", 1.0);
  timings["shadow_labels_s"] = labels_s;
  timings["pixel_layers_s"] = layers_s;
  timings["thin_shadows_s"] = thin_s;  // part of pixel_layers_s
  timings["window_shadows_s"] = window_s;  // part of pixel_layers_s
  timings["final_v_vote_s"] = final_vote_s;
  timings["layers_write_s"] = timer.Lap() - labels_s - layers_s - final_vote_s;
  double white = 1.0;
  WritePly((out / "proxy_colored.ply").string(), ColoredProxy(scene.proxy, gathered, &white));
  WriteImage((out / "envmap.exr").string(), env.radiance, {}, false);
  timings["write_s"] = timer.Lap();

  // Stage 8: a shadow caster per view from its layers (out/casters/<view>.ply).
  // The sun and up as relight reads them back from lighting.json (normalised there).
  const json casters = BuildAndWriteCasters(scene, tracer, pixels, scene.sun_direction.normalized(),
                                            plane.normal.normalized(), options.out_dir, options.caster, progress,
                                            options.fusion);
  timings["casters_s"] = timer.Lap();

  json report;
  report["format"] = "sunshift-lighting/1";
  report["scene"] = fs::absolute(scene.root).lexically_normal().string();  // relight finds the scene from anywhere
  report["sun"] = {{"direction", Vec(scene.sun_direction)}, {"color", Vec(sun_color)}, {"estimate", sun_report}};
  report["main_plane"] = {{"normal", Vec(plane.normal)}, {"offset", plane.offset},
                          {"inlier_area_fraction", plane.inlier_area_fraction}, {"found", plane.found}};
  report["sky"] = {{"model", env.sky_model_used ? "perez-preetham" : "constant (mean observed sky)"},
                   {"turbidity", Number(env.sky_fit.turbidity)},
                   {"scale", env.sky_fit.scale.allFinite() ? Vec(env.sky_fit.scale) : json(nullptr)},
                   {"rms_relative_residual", Number(env.sky_fit.rms_relative_residual)},
                   {"iterations", env.sky_fit.iterations},
                   {"converged", env.sky_fit.converged},
                   {"message", env.sky_fit.message},
                   {"samples", env.sky_fit.samples_used},
                   // What fills the unseen dome; "perez-preetham" above stays the model relighting uses.
                   {"unseen_sky", env.atmosphere_used
                                      ? json{{"model", "single-scattering atmosphere"},
                                             {"aerosol_density", Number(env.atmosphere_fit.aerosol_density)},
                                             {"scale", Vec(env.atmosphere_fit.scale)},
                                             {"rms_relative_residual", Number(env.atmosphere_fit.rms_relative_residual)},
                                             {"iterations", env.atmosphere_fit.iterations},
                                             {"converged", env.atmosphere_fit.converged},
                                             {"message", env.atmosphere_fit.message}}
                                      : json{{"model", env.sky_model_used ? "perez-preetham" : "constant"}}}};
  report["environment_map"] = {{"width", env.width}, {"height", env.height},
                               {"observed_texels", env.observed_texels},
                               {"observed_sky_texels", env.observed_sky_texels},
                               {"model_detected_sky_texels", env.model_detected_sky_texels},
                               {"diffusion_iterations", env.diffusion_iterations},
                               {"diffusion_residual", Number(env.diffusion_residual)},
                               {"diffusion_converged", env.diffusion_converged},
                               // Columns tangent, bitangent, up: texel (x, y) looks along frame ·
                               // (sinθ cosφ, sinθ sinφ, cosθ), φ = 2π(x+½)/W − π, θ = π(y+½)/H, row 0 on top.
                               {"frame", {Vec(env.frame.col(0)), Vec(env.frame.col(1)), Vec(env.frame.col(2))}}};
  report["gather"] = {{"vertices", scene.proxy.vertex_count()}, {"seen_vertices", gathered.seen_vertices},
                      {"proxy_colored_white", white}};
  // Relight reads these back to compute the same normals (geometry/normal_filter.h).
  const NormalFilterOptions& nf = options.gather.normal_filter;
  report["proxy_normals"] = {{"filter_iterations", nf.iterations}, {"range_sigma_deg", nf.range_sigma_deg},
                             {"range_cutoff_deg", nf.range_cutoff_deg},
                             {"spatial_sigma_scale", nf.spatial_sigma_scale}, {"tolerance_deg", nf.tolerance_deg},
                             {"iterations_run", gathered.normal_filter.iterations},
                             {"converged", gathered.normal_filter.converged},
                             {"last_change_deg", gathered.normal_filter.last_change_deg},
                             {"spatial_sigma_m", gathered.normal_filter.spatial_sigma_m}};
  report["irradiance"] = {{"rays_per_vertex", options.irradiance.rays_per_vertex},
                          {"rays_traced", irradiance.rays_traced}, {"seed", options.irradiance.seed},
                          {"indirect", options.irradiance.compute_indirect}};
  // What the layers model names: the multi-view passes run only with labels and more than one view.
  const bool multiview = options.label_shadows && scene.views.size() > 1;
  report["layers"] = {
      {"model", std::string(options.label_shadows ? "shadow labels + matted penumbra (stage 6)"
                                                  : "proxy visibility + matted penumbra (stage 6)") +
                    (options.refine ? " + S_env refinement and penumbra re-solve (stage 7)" : "") +
                    (options.refine && options.lattice.enabled ? " + lit lattice gaps" : "") +
                    (options.thin_shadows ? " + thin shadows by colour" : "") +
                    (options.window_shadows.enabled ? " + window-reveal shadows" : "") +
                    (multiview && options.vote_views ? " + multi-view label vote" : "") +
                    (multiview && options.vote_final_v ? " + multi-view final-v vote" : "") +
                    (options.label_shadows && options.second_pass ? " + second pass of stages 5-7" : "")},
      {"shadings", options.pixel_layers.propagate_shadings ? "image-guided propagation from the vertex pixels"
                                                           : "splatted from the vertices (barycentric)"},
      {"why", "binary visibility from the labels where labelling ran, the proxy's elsewhere; penumbra by Levin "
              "matting in a band along its boundaries; R = I / S_tot (docs/solvers.md, stage 6)"}};
  report["views"] = views_report;
  report["multiview_vote"] = {{"ran", vote_message != "off"}, {"message", vote_message}};
  report["final_v_vote"] = {{"ran", final_vote_message != "off"}, {"message", final_vote_message}};
  report["casters"] = {{"why", "thesis 4.1.2: shadow = label shadow or v_sun < 0.8, lifted along the sun by the "
                                "proxy distance; clusters without proxy support kept as standing occluders"},
                       {"views", casters["views"]}, {"fused", casters["fused"]}};
  report["timings"] = timings;
  return report;
}

}  // namespace

json Decompose(const Scene& input_scene, const DecomposeOptions& options, const Progress& progress) {
  if (options.out_dir.empty()) throw Error("decompose: no output folder given");
  // Pre-stage (geometry/proxy_refine.h): every stage below, relight and eval use the refined proxy.
  Scene refined_scene;
  json proxy_refine = json{{"ran", false}};
  if (options.proxy_refine.enabled) {
    refined_scene = input_scene;
    proxy_refine = RefineSceneProxy(&refined_scene, options.proxy_refine, options.out_dir);
  }
  const Scene& scene = options.proxy_refine.enabled ? refined_scene : input_scene;
  if (!options.second_pass_voter_v.empty() && options.second_pass_voter_v.size() != scene.views.size())
    throw Error(Format("decompose: ", options.second_pass_voter_v.size(), " oracle visibility images for ",
                       scene.views.size(), " views"));
  const RayTracer tracer(scene.proxy);
  const EarlyStages early = RunEarlyStages(scene, options, tracer, progress);
  const fs::path lighting_json = fs::path(options.out_dir) / "lighting.json";
  if (!options.second_pass) {
    json report = RunLateStages(scene, options, tracer, early, nullptr, nullptr, progress);
    report["proxy_refine"] = proxy_refine;
    WriteTextAtomically(lighting_json.string(), report.dump(2) + "\n");
    return report;
  }
  // Session 7 (docs/multiview_vote.md): stages 5-7 twice; the second pass's stage 5 takes the first
  // pass's other views' voted final v as its prior evidence.
  std::vector<Image> evidence;
  StageTimer timer;
  RunLateStages(scene, options, tracer, early, nullptr, &evidence, progress);
  const double first_s = timer.Lap();
  size_t evidence_pixels = 0;
  for (const Image& e : evidence)
    for (const float f : e.values()) evidence_pixels += f >= 0.0f;
  json report = RunLateStages(scene, options, tracer, early, &evidence, nullptr, progress);
  report["second_pass"] = {{"ran", true}, {"oracle", !options.second_pass_voter_v.empty()},
                           {"evidence_pixels", evidence_pixels}};
  report["timings"]["first_pass_s"] = first_s;  // stages 5-7 and the votes, the first time
  report["proxy_refine"] = proxy_refine;
  WriteTextAtomically(lighting_json.string(), report.dump(2) + "\n");
  return report;
}

}  // namespace sunshift
