#include "pipeline/decompose.h"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <memory>

#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>
#include <xmmintrin.h>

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

// body(k) for every view k, the views of a chunk (one per thread) in parallel: each writes only its
// own slots and every stage inside is deterministic, so the output does not depend on scheduling.
// The calling thread's SSE control word (flush-to-zero / denormals-are-zero: Embree sets them on
// the thread that creates its device) is applied in every task: a view's serial code then rounds
// as it did on the calling thread, and its denormals come out the same bits on any thread.
// Progress is reported between chunks from the calling thread (Progress is not to be called from
// two threads at once; the Python callback takes the GIL).
template <typename Body>
void ForEachView(size_t views, const char* stage, const Progress& progress, const Body& body) {
  const size_t chunk = static_cast<size_t>(std::max(1, tbb::this_task_arena::max_concurrency()));
  const unsigned control = _mm_getcsr();
  for (size_t start = 0; start < views; start += chunk) {
    progress.Report(stage, static_cast<double>(start) / views);
    tbb::parallel_for(start, std::min(views, start + chunk), [&](size_t k) {
      const unsigned saved = _mm_getcsr();
      _mm_setcsr(control);
      try {
        body(k);
      } catch (...) {
        _mm_setcsr(saved);
        throw;
      }
      _mm_setcsr(saved);
    });
  }
}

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

// After the carving (session 9): what stages 1 and 3 give from the proxy's geometry, recomputed on
// the carved mesh (view maps, the vertices' views and normals, irradiance and proxy visibility, the
// per-pixel splat); the lighting estimate (environment map, main plane, sun colour) is kept.
EarlyStages RecomputeGeometry(const Scene& scene, const DecomposeOptions& options, const RayTracer& tracer,
                              const EarlyStages& first, const Progress& progress) {
  StageTimer timer;
  EarlyStages early;
  early.plane = first.plane;
  early.env = first.env;
  early.sun_report = first.sun_report;
  early.sun_color = first.sun_color;
  early.confident_shadow = first.confident_shadow;
  early.timings = first.timings;
  for (const View& view : scene.views) early.maps.push_back(RenderViewMaps(tracer, view.camera, progress));
  early.gathered = GatherVertexRadiance(scene.proxy, scene.views, early.maps, options.gather, progress);
  early.irradiance = ComputeVertexIrradiance(tracer, early.gathered.normals, early.gathered.median_radiance,
                                             early.gathered.view_count, early.env, scene.sun_direction,
                                             options.irradiance, progress);
  for (size_t k = 0; k < scene.views.size(); ++k)
    early.pixels.push_back(SplatVertexLighting(tracer, scene.views[k].camera, early.maps[k], early.gathered.normals,
                                               early.irradiance, scene.sun_direction, options.pixels));
  early.timings["carved_geometry_s"] = timer.Lap();
  return early;
}

// Stages 5-8 and the outputs. `segments`: per view, stage 5's evidence-free part, computed by the
// first pass that runs and reused by the next (SegmentViewForLabels). `evidence_in`: per view, the
// stage-5 prior evidence of a second pass (OtherViewsShadowEvidence of a first pass), or null. With `evidence_out`, a first pass: stages
// 5-7 and the final-v vote, then the evidence for the second pass is left there and nothing is
// written: it returns only {"timings": its sub-stage times} (the evidence in final_v_vote_s).
// Without it, the layers, baselines, envmap and casters are written and the lighting.json report is
// returned; Decompose writes it, once.
json RunLateStages(const Scene& scene, const DecomposeOptions& options, const RayTracer& tracer,
                   const EarlyStages& early, std::vector<ViewSegments>* segments,
                   const std::vector<Image>* evidence_in, std::vector<Image>* evidence_out, const Progress& progress,
                   std::vector<Image>* final_v_out = nullptr) {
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
  // Sub-stage times (docs/solvers.md, "Session 8: decompose speed").
  double label_s = 0, fuse_s = 0, vote_s = 0, stage6_s = 0, band_env_s = 0, refine_s = 0, baseline_write_s = 0;
  StageTimer labels_timer;
  StageTimer sub_timer;
  std::vector<ViewShadowLabels> all_labels(scene.views.size());
  const bool segment = segments->empty();
  if (segment) segments->resize(scene.views.size());
  ForEachView(scene.views.size(), "shadow labels", progress, [&](size_t k) {
    if (options.label_shadows) {
      if (segment)
        (*segments)[k] = SegmentViewForLabels(
            scene.views[k], pixels[k], gathered.view_samples[k], irradiance, sun_color,
            confident_shadow.empty() ? ProxyCastShadowPixels(pixels[k]) : confident_shadow[k], options.shadow_labels);
      all_labels[k] = LabelSegmentedView((*segments)[k], scene.views[k], pixels[k], options.shadow_labels,
                                         evidence_in ? &(*evidence_in)[k] : nullptr);
    } else {
      all_labels[k].why = "skipped: --no-label-shadows; visibility from the proxy";
    }
  });
  label_s = sub_timer.Lap();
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
        all_labels[k] = LabelSegmentedView((*segments)[k], scene.views[k], pixels[k], options.shadow_labels, &fused[k]);
  }
  fuse_s = sub_timer.Lap();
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
  vote_s = sub_timer.Lap();
  labels_s = labels_timer.Lap();
  std::vector<IntrinsicLayers> final_layers(scene.views.size());  // written after the final-v vote
  // Per view: the seconds of stage 6, band S_env, stage 7, thin, window, the baseline's write, all.
  std::vector<std::array<double, 7>> view_s(scene.views.size());
  std::vector<json> entries(scene.views.size());
  ForEachView(scene.views.size(), "layers", progress, [&](size_t k) {
    StageTimer view_timer, step_timer;
    std::array<double, 7>& t = view_s[k];
    const View& view = scene.views[k];
    const ViewShadowLabels& labels = all_labels[k];
    // Stage 6: penumbra matte from the binary visibility, shadings to pixels, R = I / S.
    step_timer.Lap();
    // Session 8: a second pass's evidence also in stage 6's tri-map (pixel_layers.vote_trimap).
    Image trimap_oracle;
    if (evidence_in && !options.vote_trimap_oracle_v.empty())
      trimap_oracle = OracleShadowEvidence(options.vote_trimap_oracle_v[k], (*evidence_in)[k],
                                           options.vote_trimap_oracle_reach);
    const Image* trimap_evidence = !evidence_in ? nullptr
                                   : options.vote_trimap_oracle_v.empty() ? &(*evidence_in)[k] : &trimap_oracle;
    PixelLayersResult layers = ComputePixelLayers(view, pixels[k], labels.pixel_labels, gathered.view_samples[k],
                                                        irradiance, sun_color, options.pixel_layers, trimap_evidence);
    t[0] = step_timer.Lap();
    // S_env on the boundary band gathered per pixel (the dip next to casters), then stage 7.
    BandEnvResult band_env;
    if (options.band_env.enabled)
      band_env = GatherBandEnvShading(tracer, view.image.rgb, pixels[k], gathered.median_radiance, gathered.view_count,
                                      env, options.irradiance, k, options.band_env, &layers.layers);
    t[1] = step_timer.Lap();
    // Stage 7: S_env from same-reflectance pairs across the boundaries, penumbra re-solved.
    RefinementResult refined;
    if (options.refine) refined = RefineLayers(view.image.rgb, pixels[k].covered, &layers.layers, options.refinement);
    // The lit gaps of a slat lattice's shadow: stage 7's fit uncapped where it alternates.
    LatticeLiftResult lattice;
    if (options.refine) lattice = LiftLatticeShadowCap(view.image.rgb, pixels[k].covered, refined.shadow_fit,
                                                       options.lattice, &layers.layers);
    t[2] = step_timer.Lap();
    // Thin partial cast shadows the labels miss, by their colour (intrinsic/thin_shadows.h).
    ThinShadowResult thin;
    if (options.thin_shadows) {
      StageTimer thin_timer;
      thin = DetectThinShadows(view.image.rgb, view.image.valid, pixels[k], &layers.layers, options.thin);
      t[3] = thin_timer.Lap();
    }
    // Window-reveal shadows on the back faces the proxy closes (intrinsic/window_shadows.h).
    WindowShadowResult windows;
    if (options.window_shadows.enabled) {
      StageTimer window_timer;
      windows = DetectWindowShadows(view.image.rgb, view.image.valid, pixels[k], &layers.layers, options.window_shadows);
      t[4] = window_timer.Lap();
    }
    t[6] = view_timer.Lap();
    const std::string name = view.name + ".exr";
    final_layers[k] = std::move(layers.layers);
    if (!evidence_out) {
      step_timer.Lap();
      WriteImage((out / "baselines" / "proxy_only" / name).string(), PackLayers(ProxyOnlyLayers(view, pixels[k], sun_color)),
                 LayerChannelNames(), false, ExrCompression::kZipS);
      t[5] = step_timer.Lap();
    }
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
                       {"vote_demoted", layers.vote_demoted}, {"vote_soft", layers.vote_soft},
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
    entries[k] = std::move(entry);
  });
  layers_s = labels_timer.Lap();  // wall time of the loop, the baselines' writes included
  for (size_t k = 0; k < scene.views.size(); ++k) {
    views_report.push_back(std::move(entries[k]));
    // Sums over the views (thread-seconds: more than the wall time when views run in parallel).
    stage6_s += view_s[k][0], band_env_s += view_s[k][1], refine_s += view_s[k][2], thin_s += view_s[k][3];
    window_s += view_s[k][4], baseline_write_s += view_s[k][5];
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
  }
  if (final_v_out) {  // the first pass's final v, for the carving (empty where labels did not run)
    final_v_out->assign(scene.views.size(), Image());
    for (size_t k = 0; k < scene.views.size(); ++k)
      if (all_labels[k].ran) (*final_v_out)[k] = final_layers[k].visibility;
  }
  const double final_vote_s = final_vote_timer.Lap();
  const json sub_timings = {{"label_s", label_s},           {"fuse_relabel_s", fuse_s}, {"label_vote_s", vote_s},
                            {"stage6_s", stage6_s},         {"band_env_s", band_env_s}, {"refine_s", refine_s},
                            {"final_v_vote_s", final_vote_s}};
  if (evidence_out) return {{"timings", sub_timings}};  // the first pass: its times, nothing written
  for (size_t k = 0; k < scene.views.size(); ++k)
    WriteImage((out / "layers" / (scene.views[k].name + ".exr")).string(), PackLayers(final_layers[k]),
               LayerChannelNames(), false, ExrCompression::kZipS);
  progress.Report("layers", 1.0);
  timings["shadow_labels_s"] = labels_s;
  timings["pixel_layers_s"] = layers_s;
  timings["thin_shadows_s"] = thin_s;  // part of pixel_layers_s
  timings["window_shadows_s"] = window_s;  // part of pixel_layers_s
  timings["final_v_vote_s"] = final_vote_s;
  timings["layers_write_s"] = timer.Lap() - labels_s - layers_s - final_vote_s;
  timings["baselines_write_s"] = baseline_write_s;  // part of layers_write_s
  timings["late_stages"] = sub_timings;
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
  if (!options.vote_trimap_oracle_v.empty() && options.vote_trimap_oracle_v.size() != input_scene.views.size())
    throw Error(Format("decompose: ", options.vote_trimap_oracle_v.size(), " tri-map oracle images for ",
                       input_scene.views.size(), " views"));
  if (!options.second_pass_voter_v.empty() && options.second_pass_voter_v.size() != input_scene.views.size())
    throw Error(Format("decompose: ", options.second_pass_voter_v.size(), " oracle visibility images for ",
                       input_scene.views.size(), " views"));
  // Pre-stage (geometry/proxy_refine.h): every stage below, relight and eval use the refined proxy.
  Scene refined_scene;
  json proxy_refine = json{{"ran", false}};
  if (options.proxy_refine.enabled) {
    refined_scene = input_scene;
    proxy_refine = RefineSceneProxy(&refined_scene, options.proxy_refine, options.out_dir);
  }
  const Scene& scene = options.proxy_refine.enabled ? refined_scene : input_scene;
  const RayTracer tracer(scene.proxy);
  const EarlyStages early = RunEarlyStages(scene, options, tracer, progress);
  std::vector<ViewSegments> segments;
  const fs::path lighting_json = fs::path(options.out_dir) / "lighting.json";
  if (options.proxy_carve.enabled && !options.second_pass)
    throw Error("decompose: the proxy carving needs the second pass (it carves from the first pass's labels)");
  if (!options.proxy_carve.oracle_v.empty() && options.proxy_carve.oracle_v.size() != input_scene.views.size())
    throw Error(Format("decompose: ", options.proxy_carve.oracle_v.size(), " carving oracle images for ",
                       input_scene.views.size(), " views"));
  if (!options.second_pass) {
    json report = RunLateStages(scene, options, tracer, early, &segments, nullptr, nullptr, progress);
    report["proxy_refine"] = proxy_refine;
    report["proxy_carve"] = json{{"ran", false}};
    WriteTextAtomically(lighting_json.string(), report.dump(2) + "\n");
    return report;
  }
  // Session 7 (docs/multiview_vote.md): stages 5-7 twice; the second pass's stage 5 takes the first
  // pass's other views' voted final v as its prior evidence.
  std::vector<Image> evidence, first_v;
  StageTimer timer;
  const json first = RunLateStages(scene, options, tracer, early, &segments, nullptr, &evidence, progress,
                                   options.proxy_carve.enabled ? &first_v : nullptr);
  const double first_s = timer.Lap();
  // Session 9 (geometry/proxy_carve.h): the proxy carved from the first pass's sun-ray evidence; the
  // second pass runs on the carved mesh, with the geometry-dependent inputs recomputed from it.
  json proxy_carve = json{{"ran", false}};
  Scene carved_scene;
  std::unique_ptr<RayTracer> carved_tracer;
  EarlyStages carved_early;
  if (options.proxy_carve.enabled) {
    carved_scene = scene;
    const std::vector<Image>& carve_v = options.proxy_carve.oracle_v.empty() ? first_v : options.proxy_carve.oracle_v;
    proxy_carve = CarveSceneProxy(&carved_scene, tracer, early.maps, carve_v, options.proxy_carve,
                                  MeshFingerprint(input_scene.proxy), options.out_dir);
    carved_tracer = std::make_unique<RayTracer>(carved_scene.proxy);
    carved_early = RecomputeGeometry(carved_scene, options, *carved_tracer, early, progress);
    // The other views' evidence again, the first pass's final v at the carved mesh's pixels.
    std::vector<MultiViewVoteView> inputs(carved_scene.views.size());
    const Image none;
    for (size_t k = 0; k < carved_scene.views.size(); ++k)
      inputs[k] = {&carved_scene.views[k].camera, &carved_scene.views[k].image.rgb, &carved_scene.views[k].image.valid,
                   &carved_early.maps[k],
                   first_v[k].empty()                    ? &none
                   : options.second_pass_voter_v.empty() ? &first_v[k]
                                                         : &options.second_pass_voter_v[k]};
    evidence = OtherViewsShadowEvidence(carved_scene.proxy, inputs, options.final_v_vote);
    segments.clear();  // stage 5's segmentation reads the per-pixel proxy lighting: redone
    proxy_carve["second_pass_geometry_s"] = timer.Lap();
  }
  const Scene& second_scene = options.proxy_carve.enabled ? carved_scene : scene;
  const RayTracer& second_tracer = options.proxy_carve.enabled ? *carved_tracer : tracer;
  const EarlyStages& second_early = options.proxy_carve.enabled ? carved_early : early;
  size_t evidence_pixels = 0;
  for (const Image& e : evidence)
    for (const float f : e.values()) evidence_pixels += f >= 0.0f;
  json report =
      RunLateStages(second_scene, options, second_tracer, second_early, &segments, &evidence, nullptr, progress);
  report["second_pass"] = {{"ran", true}, {"oracle", !options.second_pass_voter_v.empty()},
                           {"evidence_pixels", evidence_pixels}};
  report["timings"]["first_pass_s"] = first_s;  // stages 5-7 and the votes, the first time
  report["timings"]["first_pass"] = first["timings"];
  report["proxy_refine"] = proxy_refine;
  report["proxy_carve"] = proxy_carve;
  WriteTextAtomically(lighting_json.string(), report.dump(2) + "\n");
  return report;
}

}  // namespace sunshift
