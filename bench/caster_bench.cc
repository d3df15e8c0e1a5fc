// Measures the shadow caster (stage 8) and the new-sun visibility v' (stage 9) on a scene with
// ground truth (the bundled samples/courtyard):
//
//   build/bin/caster_bench samples/courtyard [--repeat 5] [--threads N] [--speed-only | --accuracy-only]
//
// 1. Speed: one view's pose re-imaged as a synthetic 1000x1000 pinhole view of the proxy; the
//    caster from the proxy's own visibility; ms per call of BuildViewCaster, of the per-view
//    precomputation and of NewSunVisibility::Compute (rays / morphology / blur), minimum of
//    --repeat runs, beside ProxySunVisibility (the proxy-only v', rtcOccluded1M streams) in the
//    same run. Times are for comparison within one run: the machine is shared.
// 2. Accuracy, per GT relit sun: IoU of the relit shadow (v' < 0.5) against the GT relit shadow
//    (gt/relit/<tag>/<view>/visibility.exr < 0.5) on covered non-sky pixels, with casters built from
//    the GT visibility (upper bound: perfect labels) and from the proxy's visibility (what
//    `decompose` writes today), beside the proxy-only v' and the unmoved GT shadow, and ablations.
// 3. One caster for all views (FuseCasters) against per-view casters: the same IoU, and the
//    agreement of the relit shadows of overlapping views at the proxy vertices both see.
#include <tbb/global_control.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "core/error.h"
#include "geometry/view_maps.h"
#include "intrinsic/layers.h"
#include "io/image_io.h"
#include "io/scene.h"
#include "lighting/gather.h"
#include "relight/caster.h"

namespace fs = std::filesystem;
using namespace sunshift;

namespace {

// Minimum wall time of `repeat` runs; *cpu_ms gets the process CPU time (all threads) of that run,
// which the other jobs on a shared machine inflate far less than the wall time.
double TimeMs(const std::function<void()>& f, int repeat, double* cpu_ms = nullptr) {
  double best = 1e300;
  for (int i = 0; i < repeat; ++i) {
    const std::clock_t cpu_start = std::clock();
    const auto start = std::chrono::steady_clock::now();
    f();
    const double wall = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
    if (wall < best) {
      best = wall;
      if (cpu_ms) *cpu_ms = 1000.0 * static_cast<double>(std::clock() - cpu_start) / CLOCKS_PER_SEC;
    }
  }
  return best;
}

PixelLighting Lighting(const RayTracer& tracer, const Camera& camera, const Points3f& normals, const Eigen::Vector3d& sun) {
  const ViewMaps maps = RenderViewMaps(tracer, camera);
  VertexIrradiance irradiance;
  irradiance.sky_shading = Points3f::Zero(static_cast<Eigen::Index>(tracer.mesh().vertex_count()), 3);
  irradiance.indirect_shading = irradiance.sky_shading;
  return SplatVertexLighting(tracer, camera, maps, normals, irradiance, sun);
}


Image ReadGt(const fs::path& path, int channels) {
  std::vector<std::string> names;
  const Image image = ReadImageChannels(path.string(), &names);
  if (image.channels() < channels) throw Error(path.string() + ": too few channels");
  Image out(image.width(), image.height(), channels);
  for (size_t p = 0; p < image.pixel_count(); ++p)
    for (int c = 0; c < channels; ++c) out.values()[p * channels + c] = image.values()[p * image.channels() + c];
  return out;
}

struct Iou {
  size_t both = 0, either = 0;
  void Add(bool a, bool b) { both += a && b; either += a || b; }
  double Value() const { return either ? static_cast<double>(both) / either : 1.0; }
};

}  // namespace

int main(int argc, char** argv) try {
  if (argc < 2) {
    std::fprintf(stderr, "usage: caster_bench SCENE [--repeat N] [--threads N] [--speed-only | --accuracy-only]\n");
    return 1;
  }
  const std::string folder = argv[1];
  int repeat = 5, threads = 0;
  bool speed_only = false, accuracy_only = false;
  for (int i = 2; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg == "--repeat" && i + 1 < argc) repeat = std::max(1, std::atoi(argv[++i]));
    if (arg == "--threads" && i + 1 < argc) threads = std::max(1, std::atoi(argv[++i]));
    if (arg == "--speed-only") speed_only = true;
    if (arg == "--accuracy-only") accuracy_only = true;
  }
  // --threads 1 gives clean single-core times (no TBB spinning, less sensitive to other jobs).
  std::unique_ptr<tbb::global_control> limit;
  if (threads > 0)
    limit = std::make_unique<tbb::global_control>(tbb::global_control::max_allowed_parallelism, threads);
  const Scene scene = LoadScene(folder);
  const RayTracer proxy(scene.proxy);
  const Points3f normals = VertexNormals(scene.proxy);
  const Eigen::Vector3d sun = scene.sun_direction;
  const fs::path gt = scene.gt_path ? fs::path(*scene.gt_path) : fs::path(folder) / "gt";

  std::map<std::string, Eigen::Vector3d> relit_suns;
  relit_suns["original"] = scene.sun_direction;  // scored against the GT visibility itself
  for (const auto& entry : fs::directory_iterator(gt / "relit")) {
    if (!entry.is_directory()) continue;
    std::ifstream file(entry.path() / "sun.json");
    const nlohmann::json j = nlohmann::json::parse(file);
    relit_suns[entry.path().filename().string()] =
        Eigen::Vector3d(j["sun_direction"][0], j["sun_direction"][1], j["sun_direction"][2]).normalized();
  }

  // ---- 1. speed on a 1000x1000 view ---------------------------------------------------------
  if (!accuracy_only) {
    const Camera& c0 = scene.views[0].camera;
    const double scale = 1000.0 / std::max(c0.width(), c0.height());
    const Camera camera(CameraModel::kPinhole, 1000, 1000,
                        {c0.focal_x() * scale, c0.focal_y() * scale, 500.0, 500.0},
                        c0.camera_from_world_quaternion(), c0.camera_from_world_translation());
    const PixelLighting lighting = Lighting(proxy, camera, normals, sun);
    const Image labels(1000, 1000, 1, 0.5f);
    const CasterInput input{camera, lighting, lighting.visibility, labels, proxy, sun, scene.up};
    ViewCaster caster;
    const double build_ms = TimeMs([&] { caster = BuildViewCaster(input); }, repeat);
    std::unique_ptr<NewSunVisibility> relight;
    const double setup_ms = TimeMs(
        [&] { relight = std::make_unique<NewSunVisibility>(camera, lighting, proxy, caster.mesh, caster.shadow_mask, sun, scene.up); },
        repeat);
    // The reference: a ray from every domain pixel (trace_stride 1), what coarse-to-fine must match.
    NewSunOptions every_pixel;
    every_pixel.trace_stride = 1;
    const NewSunVisibility reference(camera, lighting, proxy, caster.mesh, caster.shadow_mask, sun, scene.up, every_pixel);
    NewSunOptions narrow;  // the default stride with the narrowest margin, 1 block
    narrow.trace_margin = 1;
    const NewSunVisibility narrow_margin(camera, lighting, proxy, caster.mesh, caster.shadow_mask, sun, scene.up, narrow);
    size_t covered = 0;
    for (const uint8_t m : lighting.covered.values()) covered += m;
    std::printf("speed: %s re-imaged at 1000x1000, %zu covered pixels, proxy %zu triangles, caster %zu triangles, "
                "%zu proxy triangles without caster data\n",
                scene.views[0].name.c_str(), covered, scene.proxy.triangle_count(), caster.mesh.triangle_count(),
                relight->proxy_triangles_without_data());
    const CasterCounts& k = caster.counts;
    std::printf("  caster counts: shadow %zu, attached %zu, proxy hits %zu, nearest-filled %zu, standing %zu, clusters %zu "
                "(small %zu, unsupported-standing %zu), moved to light %zu, triangles %zu built / %zu removed by %zu lit rays\n",
                k.shadow_pixels, k.attached_pixels, k.proxy_hits, k.filled_nearest, k.filled_standing, k.clusters,
                k.clusters_removed_small, k.clusters_standing, k.pixels_moved_to_light, k.triangles_built,
                k.triangles_removed_lit, k.lit_rays);
    std::printf("  BuildViewCaster %.1f ms, NewSunVisibility setup %.1f ms (min of %d)\n", build_ms, setup_ms, repeat);
    for (const auto& [tag, new_sun] : relit_suns) {
      NewSunStats best;
      best.rays_ms = best.morphology_ms = best.blur_ms = 1e300;
      best.rays_cpu_ms = best.morphology_cpu_ms = best.blur_cpu_ms = 1e300;
      double cpu = 0.0, baseline_cpu = 0.0;
      Image v_new;
      const double total = TimeMs([&] {
        NewSunStats s;
        relight->Compute(new_sun, &v_new, &s);
        best.rays_ms = std::min(best.rays_ms, s.rays_ms);
        best.morphology_ms = std::min(best.morphology_ms, s.morphology_ms);
        best.blur_ms = std::min(best.blur_ms, s.blur_ms);
        best.rays_cpu_ms = std::min(best.rays_cpu_ms, s.rays_cpu_ms);
        best.morphology_cpu_ms = std::min(best.morphology_cpu_ms, s.morphology_cpu_ms);
        best.blur_cpu_ms = std::min(best.blur_cpu_ms, s.blur_cpu_ms);
        best.rays = s.rays;
      }, repeat, &cpu);
      Image v, cosine;
      const double baseline =
          TimeMs([&] { ProxySunVisibility(proxy, lighting, new_sun, 1e-4, &v, &cosine); }, repeat, &baseline_cpu);
      Image v_ref;
      NewSunStats ref_stats;
      double reference_cpu = 0.0;
      const double reference_ms =
          TimeMs([&] { reference.Compute(new_sun, &v_ref, &ref_stats); }, repeat, &reference_cpu);
      double max_diff = 0.0, sum_diff = 0.0;
      size_t flips = 0;
      for (size_t p = 0; p < v_ref.pixel_count(); ++p) {
        const double d = std::abs(static_cast<double>(v_new.values()[p]) - v_ref.values()[p]);
        max_diff = std::max(max_diff, d);
        sum_diff += d;
        flips += (v_new.values()[p] < 0.5f) != (v_ref.values()[p] < 0.5f);
      }
      Image v_narrow;
      NewSunStats narrow_stats;
      double narrow_cpu = 0.0;
      const double narrow_ms = TimeMs([&] { narrow_margin.Compute(new_sun, &v_narrow, &narrow_stats); }, repeat, &narrow_cpu);
      size_t narrow_flips = 0;
      for (size_t p = 0; p < v_ref.pixel_count(); ++p)
        narrow_flips += (v_narrow.values()[p] < 0.5f) != (v_ref.values()[p] < 0.5f);
      std::printf("  v' %-6s: margin 1 block: %.1f ms wall, %.1f ms CPU, rays %.1f/%.1f for %zu rays, shadow flips %zu px\n",
                  tag.c_str(), narrow_ms, narrow_cpu, narrow_stats.rays_ms, narrow_stats.rays_cpu_ms, narrow_stats.rays,
                  narrow_flips);
      std::printf("  v' %-6s: %.1f ms wall, %.1f ms CPU; wall/CPU: rays %.1f/%.1f for %zu rays, morphology %.1f/%.1f, "
                  "blur %.1f/%.1f | every pixel traced: %.1f ms wall, %.1f ms CPU, rays %.1f/%.1f for %zu rays; "
                  "v' differs by max %.3g, mean %.3g, shadow flips %zu px (%.4f %%) | baseline ProxySunVisibility "
                  "%.1f ms wall, %.1f ms CPU\n",
                  tag.c_str(), total, cpu, best.rays_ms, best.rays_cpu_ms, best.rays, best.morphology_ms,
                  best.morphology_cpu_ms, best.blur_ms, best.blur_cpu_ms, reference_ms, reference_cpu,
                  ref_stats.rays_ms, ref_stats.rays_cpu_ms, ref_stats.rays, max_diff,
                  sum_diff / std::max<size_t>(v_ref.pixel_count(), 1), flips,
                  100.0 * flips / std::max<size_t>(v_ref.pixel_count(), 1), baseline, baseline_cpu);
    }
  }

  if (speed_only) return 0;

  // ---- 2. accuracy against the GT relit suns ------------------------------------------------
  std::map<std::string, std::map<std::string, Iou>> iou;  // method -> tag -> IoU
  size_t counts_standing = 0, counts_clusters = 0;
  // Kept for the fusion experiment (3.).
  struct Kept {
    PixelLighting lighting;
    Image gt_vis;
    ViewCaster gt_caster, proxy_caster;
    std::map<std::string, std::vector<int>> truth;  // per tag
  };
  std::vector<Kept> kept(scene.views.size());
  for (size_t vi = 0; vi < scene.views.size(); ++vi) {
    const View& view = scene.views[vi];
    const Camera& camera = view.camera;
    const int w = camera.width(), h = camera.height();
    kept[vi].lighting = Lighting(proxy, camera, normals, sun);
    const PixelLighting& lighting = kept[vi].lighting;
    const fs::path dir = gt / view.name;
    kept[vi].gt_vis = ReadGt(dir / "visibility.exr", 1);
    const Image& gt_vis = kept[vi].gt_vis;
    const Image sky_mask = ReadGt(dir / "sky_mask.exr", 1);
    // Scored pixels: covered by the proxy and not sky (as `sunshift eval`); truth = GT v < 0.5.
    auto gt_shadow = [&](const Image& visibility) {
      std::vector<int> mask(visibility.pixel_count(), -1);
      for (size_t p = 0; p < mask.size(); ++p)
        if (lighting.covered.values()[p] && sky_mask.values()[p] <= 0.5f) mask[p] = visibility.values()[p] < 0.5f ? 1 : 0;
      return mask;
    };
    const Image labels(w, h, 1, 0.5f);
    std::map<std::string, std::unique_ptr<NewSunVisibility>> methods;
    struct Method {
      std::string name;
      const Image* visibility;
      UnsupportedClusters policy;
      ProxyShadow proxy_shadow;
      bool filters = true;  // morphology and blur
      double shadow_visibility = 0.8;  // τ_s
      int min_cluster_pixels = 100;
      bool relative = false;  // NewSunVisibility::SetPhotographedVisibility(the caster's v)
    };
    const std::vector<Method> variants = {
        {"caster(GT v)", &gt_vis, UnsupportedClusters::kStanding, ProxyShadow::kUncontradicted},
        {"caster(GT v) without-data proxy", &gt_vis, UnsupportedClusters::kStanding, ProxyShadow::kWithoutData},
        {"caster(GT v) to-light", &gt_vis, UnsupportedClusters::kToLight, ProxyShadow::kUncontradicted},
        {"caster(GT v) +all proxy", &gt_vis, UnsupportedClusters::kStanding, ProxyShadow::kAll},
        {"caster(GT v) no proxy", &gt_vis, UnsupportedClusters::kStanding, ProxyShadow::kNone},
        {"caster(proxy v)", &lighting.visibility, UnsupportedClusters::kStanding, ProxyShadow::kUncontradicted},
        {"caster(proxy v) without-data proxy", &lighting.visibility, UnsupportedClusters::kStanding, ProxyShadow::kWithoutData},
        {"caster(proxy v) +all proxy", &lighting.visibility, UnsupportedClusters::kStanding, ProxyShadow::kAll},
        {"caster(proxy v) no proxy", &lighting.visibility, UnsupportedClusters::kStanding, ProxyShadow::kNone},
        {"caster(GT v) no filters", &gt_vis, UnsupportedClusters::kStanding, ProxyShadow::kUncontradicted, false},
        {"caster(GT v) tau_s 0.5", &gt_vis, UnsupportedClusters::kStanding, ProxyShadow::kUncontradicted, true, 0.5},
        {"caster(GT v) relative to v", &gt_vis, UnsupportedClusters::kStanding, ProxyShadow::kUncontradicted, true, 0.8, 100, true},
        {"caster(proxy v) relative to v", &lighting.visibility, UnsupportedClusters::kStanding, ProxyShadow::kUncontradicted, true, 0.8, 100, true},
        {"caster(GT v) clusters >= 10 px", &gt_vis, UnsupportedClusters::kStanding, ProxyShadow::kUncontradicted, true, 0.8, 10},
        {"caster(proxy v) +all, no filters", &lighting.visibility, UnsupportedClusters::kStanding, ProxyShadow::kAll, false},
    };
    for (const Method& m : variants) {
      CasterOptions options;
      options.unsupported_clusters = m.policy;
      options.shadow_visibility = m.shadow_visibility;
      options.min_cluster_pixels = m.min_cluster_pixels;
      const ViewCaster caster = BuildViewCaster({camera, lighting, *m.visibility, labels, proxy, sun, scene.up}, options);
      if (m.name == "caster(GT v)") {
        counts_standing += caster.counts.clusters_standing;
        counts_clusters += caster.counts.clusters;
        kept[vi].gt_caster = caster;
      }
      if (m.name == "caster(proxy v)") kept[vi].proxy_caster = caster;
      NewSunOptions relight_options;
      relight_options.proxy_shadow = m.proxy_shadow;
      if (!m.filters) {
        relight_options.morphology_radius = 0;
        relight_options.blur_sigma_px = 0.0;
      }
      methods[m.name] =
          std::make_unique<NewSunVisibility>(camera, lighting, proxy, caster.mesh, caster.shadow_mask, sun, scene.up, relight_options);
      if (m.relative) methods[m.name]->SetPhotographedVisibility(*m.visibility, sun);
    }
    for (const auto& [tag, new_sun] : relit_suns) {
      kept[vi].truth[tag] = tag == "original" ? gt_shadow(gt_vis)
                                              : gt_shadow(ReadGt(gt / "relit" / tag / view.name / "visibility.exr", 1));
      const std::vector<int>& truth = kept[vi].truth[tag];
      auto score = [&](const std::string& method, const std::function<bool(size_t)>& shadow) {
        for (size_t p = 0; p < truth.size(); ++p)
          if (truth[p] >= 0) iou[method][tag].Add(shadow(p), truth[p] == 1);
      };
      for (const auto& [key, relight] : methods) {
        const Image v = relight->Compute(new_sun);
        score(key, [&](size_t p) { return v.values()[p] < 0.5f; });
      }
      Image pv, pc;
      ProxySunVisibility(proxy, lighting, new_sun, 1e-4, &pv, &pc);
      score("proxy-only v'", [&](size_t p) { return pv.values()[p] < 0.5f; });
      score("GT v unmoved", [&](size_t p) { return gt_vis.values()[p] < 0.5f; });
    }
  }
  // ---- 3. one caster for all views: accuracy and agreement between views --------------------
  // Agreement: every proxy vertex two views both see (projected on a covered pixel whose point is
  // within 2 % of the depth, facing the new sun with cos >= 0.25), compared as shadow (v' < 0.5) or
  // not in each; reported as the fraction of pairs that agree and the IoU of the two shadow sets.
  std::map<std::string, std::map<std::string, Iou>> agreement_iou;
  std::map<std::string, std::map<std::string, std::pair<size_t, size_t>>> agreement;  // agree, total
  FusionCounts gt_fusion, proxy_fusion;
  {
    std::vector<const ViewCaster*> gt_casters, proxy_casters;
    std::vector<FusionView> gt_views, proxy_views;
    for (const Kept& k : kept) {
      gt_casters.push_back(&k.gt_caster);
      proxy_casters.push_back(&k.proxy_caster);
      gt_views.push_back({k.lighting, k.gt_caster.shadow_mask});
      proxy_views.push_back({k.lighting, k.proxy_caster.shadow_mask});
    }
    const Mesh fused_gt = FuseCasters(gt_casters, gt_views, proxy, sun, scene.up, {}, &gt_fusion);
    const Mesh fused_proxy = FuseCasters(proxy_casters, proxy_views, proxy, sun, scene.up, {}, &proxy_fusion);
    // Vertex -> pixel per view (-1: not seen).
    const size_t nv = scene.proxy.vertex_count();
    std::vector<std::vector<int>> seen(kept.size(), std::vector<int>(nv, -1));
    for (size_t vi = 0; vi < kept.size(); ++vi) {
      const Camera& camera = scene.views[vi].camera;
      const PixelLighting& L = kept[vi].lighting;
      for (size_t v = 0; v < nv; ++v) {
        const Eigen::Vector3d x = scene.proxy.vertices.row(static_cast<Eigen::Index>(v)).transpose().cast<double>();
        const auto pixel = camera.ImageFromWorld(x);
        if (!pixel) continue;
        const int px = static_cast<int>(std::floor(pixel->x())), py = static_cast<int>(std::floor(pixel->y()));
        if (px < 0 || py < 0 || px >= camera.width() || py >= camera.height() || !L.covered.at(px, py)) continue;
        const double depth = (camera.camera_from_world_rotation() * x + camera.camera_from_world_translation()).z();
        const Eigen::Vector3d p = Eigen::Map<const Eigen::Vector3f>(L.position_world.pixel(px, py)).cast<double>();
        if ((p - x).norm() <= 0.02 * depth) seen[vi][v] = py * camera.width() + px;
      }
    }
    struct Relighters {
      std::unique_ptr<NewSunVisibility> gt_alone, gt_fused, proxy_alone, proxy_fused;
    };
    std::vector<Relighters> relighters(kept.size());
    for (size_t vi = 0; vi < kept.size(); ++vi) {
      const Camera& camera = scene.views[vi].camera;
      const Kept& k = kept[vi];
      relighters[vi].gt_alone = std::make_unique<NewSunVisibility>(camera, k.lighting, proxy, k.gt_caster.mesh,
                                                                   k.gt_caster.shadow_mask, sun, scene.up);
      relighters[vi].gt_fused = std::make_unique<NewSunVisibility>(camera, k.lighting, proxy, fused_gt,
                                                                   k.gt_caster.shadow_mask, sun, scene.up);
      relighters[vi].proxy_alone = std::make_unique<NewSunVisibility>(camera, k.lighting, proxy, k.proxy_caster.mesh,
                                                                      k.proxy_caster.shadow_mask, sun, scene.up);
      relighters[vi].proxy_fused = std::make_unique<NewSunVisibility>(camera, k.lighting, proxy, fused_proxy,
                                                                      k.proxy_caster.shadow_mask, sun, scene.up);
    }
    for (const auto& [tag, new_sun] : relit_suns) {
      std::map<std::string, std::vector<Image>> v;  // method -> per view
      for (size_t vi = 0; vi < kept.size(); ++vi) {
        v["caster(GT v) per view"].push_back(relighters[vi].gt_alone->Compute(new_sun));
        v["caster(GT v) fused"].push_back(relighters[vi].gt_fused->Compute(new_sun));
        v["caster(proxy v) per view"].push_back(relighters[vi].proxy_alone->Compute(new_sun));
        v["caster(proxy v) fused"].push_back(relighters[vi].proxy_fused->Compute(new_sun));
        Image pv, pc;
        ProxySunVisibility(proxy, kept[vi].lighting, new_sun, 1e-4, &pv, &pc);
        v["proxy-only v'"].push_back(pv);
      }
      for (const auto& [method, images] : v) {
        if (method.find("fused") != std::string::npos)
          for (size_t vi = 0; vi < kept.size(); ++vi) {
            const std::vector<int>& truth = kept[vi].truth.at(tag);
            for (size_t p = 0; p < truth.size(); ++p)
              if (truth[p] >= 0) iou[method][tag].Add(images[vi].values()[p] < 0.5f, truth[p] == 1);
          }
        auto& [agree, total] = agreement[method][tag];
        for (size_t vertex = 0; vertex < nv; ++vertex)
          for (size_t i = 0; i < kept.size(); ++i) {
            const int pi = seen[i][vertex];
            if (pi < 0) continue;
            const Eigen::Vector3f ni = Eigen::Map<const Eigen::Vector3f>(kept[i].lighting.normal_world.data() + 3 * pi);
            if (ni.dot(new_sun.cast<float>()) < 0.25f) continue;
            for (size_t j = i + 1; j < kept.size(); ++j) {
              const int pj = seen[j][vertex];
              if (pj < 0) continue;
              const bool si = images[i].values()[static_cast<size_t>(pi)] < 0.5f;
              const bool sj = images[j].values()[static_cast<size_t>(pj)] < 0.5f;
              agree += si == sj;
              ++total;
              agreement_iou[method][tag].Add(si, sj);
            }
          }
      }
    }
  }

  std::printf("\naccuracy: relit shadow IoU (v' < 0.5) against the GT relit shadow, all %zu views\n", scene.views.size());
  std::printf("  (covered non-sky pixels, truth gt/relit/<tag>/<view>/visibility.exr < 0.5; %zu of %zu GT-visibility "
              "clusters used the standing prior)\n",
              counts_standing, counts_clusters);
  std::printf("  %-36s", "method");
  for (const auto& [tag, s] : relit_suns) std::printf(" %8s", tag.c_str());
  std::printf("\n");
  for (const auto& [method, tags] : iou) {
    std::printf("  %-36s", method.c_str());
    for (const auto& [tag, s] : relit_suns) std::printf(" %8.3f", tags.at(tag).Value());
    std::printf("\n");
  }
  std::printf("\nagreement between overlapping views of the relit shadow at shared proxy vertices "
              "(agree fraction / shadow IoU between the two views)\n");
  std::printf("  fusion: GT-v casters %zu triangles in, %zu removed by %zu lit rays; proxy-v casters %zu in, %zu removed\n",
              gt_fusion.triangles_in, gt_fusion.triangles_removed, gt_fusion.lit_rays, proxy_fusion.triangles_in,
              proxy_fusion.triangles_removed);
  std::printf("  %-36s", "method");
  for (const auto& [tag, s] : relit_suns) std::printf(" %15s", tag.c_str());
  std::printf("\n");
  for (const auto& [method, tags] : agreement) {
    std::printf("  %-36s", method.c_str());
    for (const auto& [tag, s] : relit_suns) {
      const auto& [agree, total] = tags.at(tag);
      std::printf("   %5.3f / %5.3f", total ? static_cast<double>(agree) / total : 1.0,
                  agreement_iou[method][tag].Value());
    }
    std::printf("\n");
  }
  return 0;
} catch (const std::exception& e) {
  std::fprintf(stderr, "caster_bench: %s\n", e.what());
  return 1;
}
