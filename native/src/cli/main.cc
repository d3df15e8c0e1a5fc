// The `sunshift` command line: the same pipeline the Python module and the Blender add-on call.
// Exit codes: 0 success, 1 bad input (one-line reason on stderr), (2 was "not implemented yet"),
// 3 internal error (a bug: please report it), 130 interrupted.
#include <CLI/CLI.hpp>

#include <iostream>
#include <string>
#include <vector>

#include "core/error.h"
#include "io/scene.h"
#include "io/atomic_file.h"
#include "io/image_io.h"
#include "pipeline/decompose.h"
#include "pipeline/evaluate.h"
#include "pipeline/info.h"
#include "pipeline/relight.h"


namespace {

constexpr int kExitBadInput = 1;
constexpr int kExitInternal = 3;

// Progress on stderr, one line per stage and tenth, so logs stay readable in CI and pipelines.
sunshift::Progress StderrProgress(bool quiet) {
  if (quiet) return sunshift::Progress();
  auto last = std::make_shared<std::pair<std::string, int>>("", -1);
  return sunshift::Progress([last](const std::string& stage, double fraction) {
    const int tenth = static_cast<int>(fraction * 10.0);
    if (stage != last->first || tenth != last->second) {
      std::cerr << "[sunshift] " << stage << " " << tenth * 10 << " %\n";
      *last = {stage, tenth};
    }
    return true;
  });
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"Sunshift: multi-view intrinsic decomposition and relighting of photographed scenes"};
  app.require_subcommand(1);
  app.fallthrough();  // -q may follow the subcommand
  bool quiet = false;
  app.add_flag("-q,--quiet", quiet, "no progress on stderr");

  std::string scene_dir, out_dir, report_path, time, tag;
  bool json = false;
  std::vector<double> sun_dir;

  CLI::App* info = app.add_subcommand("info", "load a scene and describe its views, proxy and sun");
  info->add_option("SCENE", scene_dir, "scene folder (with scene.json)")->required();
  info->add_flag("--json", json, "print JSON instead of text");

  CLI::App* decompose = app.add_subcommand("decompose", "split every photo into intrinsic layers");
  decompose->add_option("SCENE", scene_dir, "scene folder")->required();
  decompose->add_option("-o,--out", out_dir, "output folder")->required();
  int rays = 256;
  decompose->add_option("--rays", rays, "hemisphere rays per vertex for sky and indirect shading")
      ->check(CLI::Range(1, 65536))->capture_default_str();
  bool label_shadows = true;
  decompose->add_flag("--label-shadows,!--no-label-shadows", label_shadows,
                      "stage-5 shadow labels (default); --no-label-shadows keeps the proxy's visibility");
  bool refine = true;
  decompose->add_flag("--refine,!--no-refine", refine,
                      "stage-7 S_env refinement and penumbra re-solve (default); --no-refine stops after stage 6");
  bool thin_shadows = true;
  decompose->add_flag("--thin-shadows,!--no-thin-shadows", thin_shadows,
                      "thin partial cast shadows found by their sun/sky colour after stage 7 (default)");
  bool lattice_lift = true;
  decompose->add_flag("--lattice-lift,!--no-lattice-lift", lattice_lift,
                      "after stage 7, the lit gaps of a slat lattice's shadow (default; needs stage 7)");
  bool window_shadows = true;
  decompose->add_flag("--window-shadows,!--no-window-shadows", window_shadows,
                      "the reveal's shadow on a window's dark back face, from its own lit level (default)");
  bool window_rim_shadow = true;
  decompose->add_flag("--window-rim-shadow,!--no-window-rim-shadow", window_rim_shadow,
                      "a window whose rim is in cast shadow all round is in shadow too (intrinsic/window_shadows.h; default)");
  int normal_filter = sunshift::NormalFilterOptions().iterations;
  decompose->add_option("--normal-filter", normal_filter,
                        "iterations of bilateral filtering of the proxy's triangle normals before its vertex normals "
                        "(geometry/normal_filter.h; decompose, casters and relight use them); 0 = off")
      ->check(CLI::Range(0, 1000))->capture_default_str();
  int band_env_px = 0;
  decompose->add_option("--band-env-px", band_env_px,
                        "S_env gathered per pixel through the proxy within this many px of the shadow boundaries "
                        "(before stage 7; 10 covers stage 7's reach); 0 (default) keeps the vertex splat")
      ->check(CLI::Range(0, 1000))->capture_default_str();
  bool refine_proxy = sunshift::ProxyRefineOptions().enabled;
  decompose->add_flag("--refine-proxy,!--no-refine-proxy", refine_proxy,
                      "before stage 1, move the proxy's vertices along their normals to where the photos agree "
                      "(geometry/proxy_refine.h; writes out/proxy_refined.ply, which relight and eval use)");
  bool split_terminators = sunshift::ShadowLabelOptions().split_terminators;
  decompose->add_flag("--split-terminators,!--no-split-terminators", split_terminators,
                      "relabel shadow at the proxy's terminator lit where the photo is above the midpoint of its "
                      "same-material shadow and lit levels (docs/labelling.md)");
  const sunshift::LitVote default_vote = sunshift::FusionOptions().lit_vote;
  std::string lit_vote = default_vote == sunshift::LitVote::kContinuous ? "continuous"
                         : default_vote == sunshift::LitVote::kNarrow   ? "narrow"
                                                                        : "threshold";
  decompose->add_option("--lit-vote", lit_vote,
                        "the fused caster's lit-ray vote: a whole vote per pixel with v >= 0.8 (threshold), "
                        "smoothsteps across the mask's two thresholds (continuous), or the same ramps narrowed "
                        "to keep the threshold's evidence (narrow) (docs/casters.md; relight and eval fuse as "
                        "lighting.json records)")
      ->check(CLI::IsMember({"threshold", "continuous", "narrow"}))->capture_default_str();
  sunshift::ProxyCarveStageOptions carve;
  decompose->add_flag("--carve-proxy,!--no-carve-proxy", carve.enabled,
                      "between the passes, carve the proxy where the first pass's confidently lit pixels' sun rays "
                      "cross it; the second pass, casters, relight and eval use out/proxy_carved.ply "
                      "(docs/labelling.md, session 9)");
  std::string carve_rays = "sun";
  decompose->add_option("--carve-rays", carve_rays,
                        "--carve-proxy: the free-space evidence that carves: 'sun' (the first pass's lit pixels' sun "
                        "rays), 'camera' (pixels that see through a proxy blob, from the photos), or 'both'")
      ->check(CLI::IsMember({"sun", "camera", "both"}));
  std::string carve_evidence = "labels";
  decompose->add_option("--carve-evidence", carve_evidence,
                        "diagnostic: 'gt' carves from the GT visibility (gt/<view>/visibility.exr) instead of the "
                        "first pass's labels")
      ->check(CLI::IsMember({"labels", "gt"}))->capture_default_str();
  decompose->add_option("--carve-lit-v", carve.evidence.lit_v, "--carve-proxy: final v at or above which a pixel is confidently lit")
      ->check(CLI::Range(0.5, 1.0))->capture_default_str();
  decompose->add_option("--carve-min-free", carve.carve.min_free, "--carve-proxy: free weight (lit rays) a voxel needs")
      ->check(CLI::Range(0.01, 1000.0))->capture_default_str();
  decompose->add_option("--carve-support-ratio", carve.carve.support_ratio,
                        "--carve-proxy: a voxel is free where its free weight >= this x its support (shadowed rays)")
      ->check(CLI::Range(0.0, 1000.0))->capture_default_str();
  decompose->add_option("--carve-max-offset", carve.carve.max_offset_m, "--carve-proxy: cap of a vertex's inward move (m)")
      ->check(CLI::Range(0.001, 5.0))->capture_default_str();
  decompose->add_option("--carve-voxel", carve.carve.voxel_m, "--carve-proxy: grid spacing (m)")
      ->check(CLI::Range(0.005, 1.0))->capture_default_str();
  decompose->add_option("--carve-smoothness", carve.carve.smoothing.smoothness,
                        "--carve-proxy: smoothness weight of the offsets' denoising")
      ->check(CLI::Range(0.0, 100.0))->capture_default_str();
  bool vote_views = true;
  decompose->add_flag("--vote-views,!--no-vote-views", vote_views,
                      "multi-view vote on the stage-5 labels through the proxy (default); --no-vote-views labels each view alone");
  bool vote_final_v = true;
  decompose->add_flag("--vote-final-v,!--no-vote-final-v", vote_final_v,
                      "after every pass, the multi-view vote again with the views' final v (default); "
                      "--no-vote-final-v keeps each view's v");
  double final_v_margin = sunshift::MultiViewVoteOptions().margin;
  decompose->add_option("--final-v-vote-margin", final_v_margin,
                        "the final-v vote moves a pixel where its voters' mean is this far from 1/2 (docs/multiview_vote.md)")
      ->check(CLI::Range(0.0, 0.49))->capture_default_str();
  bool final_v_just_across = false;
  decompose->add_flag("--final-v-vote-just-across", final_v_just_across,
                      "a pixel the final-v vote moves takes v just across 1/2 instead of its voters' mean");
  bool second_pass = true, second_pass_oracle = false;
  decompose->add_flag("--second-pass,!--no-second-pass", second_pass,
                      "stages 5-7 twice, the second stage 5 with the other views' voted final v as prior evidence "
                      "(default; docs/multiview_vote.md); --no-second-pass runs them once");
  decompose->add_flag("--second-pass-oracle-gt", second_pass_oracle,
                      "diagnostic: the second pass's evidence from the other views' GT visibility (gt/<view>/visibility.exr)");
  sunshift::VoteTrimapOptions vote_trimap;
  decompose->add_flag("--vote-trimap,!--no-vote-trimap", vote_trimap.enabled,
                      "the second pass's other-view evidence also in stage 6's tri-map: disputed known pixels "
                      "unknown, a soft constraint toward the voters' v (docs/multiview_vote.md, session 8)");
  decompose->add_option("--vote-trimap-weight", vote_trimap.soft_weight,
                        "soft constraint weight of --vote-trimap, as a fraction of the hard constraints' weight")
      ->check(CLI::Range(0.0, 1.0))->capture_default_str();
  bool vote_trimap_no_demote = false;
  decompose->add_flag("--vote-trimap-no-demote", vote_trimap_no_demote,
                      "--vote-trimap keeps every known pixel known (the soft term in the band only)");
  std::string vote_trimap_oracle;
  decompose->add_option("--vote-trimap-oracle", vote_trimap_oracle,
                        "diagnostic: --vote-trimap's evidence from the GT visibility, where the real evidence "
                        "reaches (reach, known-reach) or everywhere (all, known-all); known-*: the tri-map's known "
                        "pixels take the GT's binary value, the band stays ours")
      ->check(CLI::IsMember({"reach", "all", "known-reach", "known-all"}));
  std::string unseen_sky = "atmosphere";
  decompose->add_option("--unseen-sky", unseen_sky,
                        "model of the sky no photo sees: atmosphere (single scattering, default) or preetham")
      ->check(CLI::IsMember({"atmosphere", "preetham"}))->capture_default_str();

  CLI::App* relight = app.add_subcommand("relight", "re-render the decomposed views for a new sun");
  relight->add_option("OUT", out_dir, "folder written by decompose")->required();
  auto* dir_option = relight->add_option("--sun-dir", sun_dir, "unit vector towards the new sun")->expected(3);
  relight->add_option("--time", time, "ISO-8601 time with offset (uses the scene's latitude/longitude)")
      ->excludes(dir_option);
  relight->add_option("--tag", tag, "name of the output folder out/relit/<tag> (default: el<deg>_az<deg>)");
  std::string relight_scene, sun_radiance = "atmosphere";
  relight->add_option("--scene", relight_scene, "scene folder (default: the one out/lighting.json names)");
  relight->add_option("--sun-radiance", sun_radiance,
                      "atmosphere: the sun dims and reddens with air mass; fixed: constant (like a lamp)")
      ->check(CLI::IsMember({"atmosphere", "fixed"}))->capture_default_str();
  bool no_preview = false;
  relight->add_flag("--no-preview", no_preview, "do not write the sRGB .png previews");
  bool per_view_casters = false;
  relight->add_flag("--per-view-casters", per_view_casters,
                    "each view's own shadow caster (default: one caster fused from all views)");

  CLI::App* eval = app.add_subcommand("eval", "score a decomposition against ground truth");
  eval->add_option("SCENE", scene_dir, "scene folder with gt/")->required();
  eval->add_option("OUT", out_dir, "folder written by decompose")->required();
  eval->add_option("--json", report_path, "write the report here");
  eval->add_flag("--per-view-casters", per_view_casters,
                 "relight the method with each view's own caster (default: one fused caster)");
  std::string casters_from;
  eval->add_option("--casters-from", casters_from,
                   "relight OUT's layers through the casters of another decompose's output (default: OUT's own)");

  CLI11_PARSE(app, argc, argv);

  try {
    if (*info) {
      sunshift::SceneLoadOptions options;
      const sunshift::Scene scene = sunshift::LoadScene(scene_dir, options, StderrProgress(quiet));
      std::cout << (json ? sunshift::DescribeSceneJson(scene) + "\n" : sunshift::DescribeSceneText(scene));
      return 0;
    }
    if (*decompose) {
      const sunshift::Scene scene = sunshift::LoadScene(scene_dir, {}, StderrProgress(quiet));
      sunshift::DecomposeOptions options;
      options.out_dir = out_dir;
      options.irradiance.rays_per_vertex = rays;
      options.label_shadows = label_shadows;
      options.refine = refine;
      options.thin_shadows = thin_shadows;
      options.lattice.enabled = lattice_lift;
      options.window_shadows.enabled = window_shadows;
      options.window_shadows.inherit_ring_shadow = window_rim_shadow;
      options.band_env.enabled = band_env_px > 0;
      options.band_env.band_px = band_env_px;
      options.gather.normal_filter.iterations = normal_filter;
      options.shadow_labels.split_terminators = split_terminators;
      options.fusion.lit_vote = lit_vote == "continuous" ? sunshift::LitVote::kContinuous
                                : lit_vote == "narrow"     ? sunshift::LitVote::kNarrow
                                                           : sunshift::LitVote::kThreshold;
      options.proxy_refine.enabled = refine_proxy;
      options.vote_views = vote_views;
      options.vote_final_v = vote_final_v;
      options.final_v_vote.margin = final_v_margin;
      options.final_v_vote.move_to_mean = !final_v_just_across;
      options.second_pass = second_pass || second_pass_oracle;
      const auto read_gt_visibility = [&](const std::string& flag) {
        if (!scene.gt_path) throw sunshift::Error(scene_dir + ": " + flag + " needs a scene with a 'gt' folder");
        std::vector<sunshift::Image> out;
        for (const sunshift::View& view : scene.views) {
          const std::string path = *scene.gt_path + "/" + view.name + "/visibility.exr";
          const sunshift::Image all = sunshift::ReadImageChannels(path);
          if (all.width() != view.camera.width() || all.height() != view.camera.height())
            throw sunshift::Error(sunshift::Format(path, ": not ", view.camera.width(), "x", view.camera.height()));
          sunshift::Image v(all.width(), all.height(), 1);
          for (size_t p = 0; p < v.pixel_count(); ++p) v.values()[p] = all.values()[p * all.channels()];
          out.push_back(std::move(v));
        }
        return out;
      };
      if (second_pass_oracle) options.second_pass_voter_v = read_gt_visibility("--second-pass-oracle-gt");
      options.proxy_carve = carve;
      options.proxy_carve.sun_rays = carve_rays != "camera";
      options.proxy_carve.camera_rays = carve_rays != "sun";
      options.proxy_carve.camera_weight = carve.carve.min_free;
      if (carve_evidence == "gt") {
        if (!carve.enabled) throw sunshift::Error("--carve-evidence gt needs --carve-proxy");
        options.proxy_carve.oracle_v = read_gt_visibility("--carve-evidence gt");
      }
      vote_trimap.demote = !vote_trimap_no_demote;
      if (!vote_trimap_oracle.empty()) {
        vote_trimap.enabled = true;
        vote_trimap.known_from_evidence = vote_trimap_oracle.rfind("known-", 0) == 0;
        options.vote_trimap_oracle_v = read_gt_visibility("--vote-trimap-oracle");
        options.vote_trimap_oracle_reach = vote_trimap_oracle.find("reach") != std::string::npos;
      }
      options.pixel_layers.vote_trimap = vote_trimap;
      options.environment.unseen_sky = unseen_sky == "preetham"
                                           ? sunshift::EnvMapOptions::UnseenSky::kPreetham
                                           : sunshift::EnvMapOptions::UnseenSky::kAtmosphere;
      const nlohmann::json report = sunshift::Decompose(scene, options, StderrProgress(quiet));
      const auto& color = report["sun"]["color"];
      std::cout << "sun colour " << color[0] << " " << color[1] << " " << color[2] << ", sky "
                << report["sky"]["model"].get<std::string>() << " (unseen sky: "
                << report["sky"]["unseen_sky"]["model"].get<std::string>() << "), layers: " << report["layers"]["model"].get<std::string>() << "\n"
                << "wrote " << out_dir << "/{lighting.json,envmap.exr,proxy_colored.ply,layers/}\n";
      return 0;
    }
    if (*relight) {
      sunshift::RelightOptions options;
      options.out_dir = out_dir;
      options.scene_dir = relight_scene;
      if (!sun_dir.empty()) options.sun_direction = Eigen::Vector3d(sun_dir[0], sun_dir[1], sun_dir[2]);
      if (!time.empty()) options.time = time;
      if (!options.sun_direction && !options.time) {
        std::cerr << "sunshift relight: give the new sun with --sun-dir X Y Z or --time T\n";
        return kExitBadInput;
      }
      options.tag = tag;
      options.sun_radiance = sun_radiance == "fixed" ? sunshift::SunRadiance::kFixed : sunshift::SunRadiance::kAtmosphere;
      options.previews = !no_preview;
      options.fused_casters = !per_view_casters;
      const nlohmann::json report = sunshift::RelightViews(options, StderrProgress(quiet));
      const std::string written = report["tag"].get<std::string>();
      std::cout << "relit " << report["views"].size() << " views for sun elevation "
                << report["sun"]["elevation_deg"].get<double>() << " deg; wrote " << out_dir << "/relit/" << written
                << "/\n";
      return 0;
    }
    if (*eval) {
      const sunshift::Scene scene = sunshift::LoadScene(scene_dir, {}, StderrProgress(quiet));
      sunshift::EvaluateOptions options;
      options.out_dir = out_dir;
      options.fused_casters = !per_view_casters;
      options.casters_from = casters_from;
      const nlohmann::json report = sunshift::Evaluate(scene, options, StderrProgress(quiet));
      if (!report_path.empty()) sunshift::WriteTextAtomically(report_path, report.dump(2) + "\n");
      std::cout << sunshift::FormatEvaluationTable(report);
      return 0;
    }
  } catch (const sunshift::Cancelled&) {
    std::cerr << "sunshift: interrupted\n";
    return 130;
  } catch (const sunshift::Error& e) {
    std::cerr << "sunshift: error: " << e.what() << "\n";
    return kExitBadInput;
  } catch (const std::exception& e) {
    std::cerr << "sunshift: internal error (please report): " << e.what() << "\n";
    return kExitInternal;
  }
  return kExitInternal;
}
