// `sunshift decompose`: the pipeline stages in order, their outputs written to the out folder.
// Stages 1–4 (gather, environment, irradiance, sun colour), 5 (shadow labels, unless turned off)
// and 6 (per-pixel layers), and the proxy-only baseline layers.
#pragma once

#include <nlohmann/json.hpp>
#include <string>

#include "core/progress.h"
#include "intrinsic/band_env.h"
#include "intrinsic/layers.h"
#include "intrinsic/lattice.h"
#include "intrinsic/multiview_vote.h"
#include "intrinsic/pixel_layers.h"
#include "intrinsic/refinement.h"
#include "intrinsic/shadow_labels.h"
#include "intrinsic/thin_shadows.h"
#include "intrinsic/window_shadows.h"
#include "io/scene.h"
#include "lighting/envmap.h"
#include "lighting/gather.h"
#include "lighting/irradiance.h"
#include "lighting/sun_color.h"
#include "relight/caster.h"
#include "geometry/proxy_refine.h"
#include "pipeline/refined_proxy.h"

namespace sunshift {

struct DecomposeOptions {
  std::string out_dir;
  // Pre-stage: the proxy's vertices moved to where the photos agree (geometry/proxy_refine.h; off).
  ProxyRefineOptions proxy_refine;
  GatherOptions gather;
  MainPlaneOptions main_plane;
  EnvMapOptions environment;
  IrradianceOptions irradiance;
  PixelLightingOptions pixels;
  SunColorOptions sun_color;
  ShadowLabelOptions shadow_labels;
  PixelLayersOptions pixel_layers;
  // Stage 5 labels (proxy prior + image evidence, docs/labelling.md): on the bundled courtyard
  // shadow F1 0.912 and reflectance LMSE 0.0124 against 0.835 / 0.0241 for the proxy's visibility.
  bool label_shadows = true;
  // Multi-view fusion: stage 5 twice, the second pass with the other views' votes at the vertices
  // (FuseLabelsAcrossViews). Off: on the courtyard F1 0.912 -> 0.911 (weight 0.5), 0.910 (0.8), +1.4 s.
  bool fuse_views = false;
  // Multi-view vote at pixel density after stage 5 (intrinsic/multiview_vote.h): each pixel takes
  // the majority of its own label and the photo-consistent other views' labels at its proxy point.
  // Courtyard F1 0.9371 -> 0.9387, LMSE 0.0106 -> 0.0104, relit PSNR -0.001 to +0.03 dB; F1 gains
  // at proxy levels 0, 1, 3 too (+0.003 to +0.005; docs/multiview_vote.md).
  bool vote_views = true;
  MultiViewVoteOptions multiview_vote;
  // The same vote after every pass, with the views' final v (VoteFinalVisibilityAcrossViews): a
  // pixel whose v the photo-consistent voters and itself put confidently across ½ takes their mean v.
  // Same session: courtyard F1 0.9387 -> 0.9410 (P 0.9114 -> 0.9148, R 0.9694 -> 0.9702), relit PSNR
  // within -0.002 / +0.007 dB; levels 0 / 1 / 3 +0.0009 / +0.0028 / -0.0004 (docs/multiview_vote.md).
  bool vote_final_v = true;
  MultiViewVoteOptions final_v_vote;
  // A second pass of stages 5-7 (session 7): its stage 5 takes the first pass's other views' voted
  // final v (OtherViewsShadowEvidence) as prior evidence beside the proxy's, weighted as the vertex
  // fusion (ShadowLabelOptions::fusion_weight); then the votes again. Same session, courtyard F1
  // 0.9426 -> 0.9440, levels 0 / 1 / 3 +0.0005 / +0.0013 / +0.0109, reflectance LMSE lower at every
  // level, relit PSNR -0.041 to +0.231 dB; decompose ~1.2-1.4x (docs/multiview_vote.md, "Session 7").
  bool second_pass = true;
  // Session 9 (geometry/proxy_carve.h, off): between the first and the second pass, the proxy carved
  // where the first pass's confidently lit pixels' sun rays cross it; the second pass, stage 8,
  // relight and eval use the carved mesh (out/proxy_carved.ply). Needs the second pass.
  ProxyCarveStageOptions proxy_carve;
  // Oracle (diagnostic): one image per view (the GT visibility) as the second pass's voters instead
  // of the first run's final v; empty for the real second pass.
  std::vector<Image> second_pass_voter_v;
  // Oracle (diagnostic, session 8): one GT visibility image per view as the second pass's stage-6
  // tri-map evidence (pixel_layers.vote_trimap) instead of the other views' voted v: at the
  // pixels the real evidence reaches (vote_trimap_oracle_reach) or everywhere.
  std::vector<Image> vote_trimap_oracle_v;
  bool vote_trimap_oracle_reach = true;
  // Stage 7 (thesis 3.5), on by default since session 4: with the atmosphere sky and the delta
  // cosine its penumbra re-solve raises relit PSNR at every GT sun of proxy levels 0-3 but one
  // (level 3 az+40 -0.05 dB); courtyard +0.19/+0.08/+0.34/+0.12 dB, shadow F1 0.9311 -> 0.9291
  // (levels 0/1/3 gain 0.003-0.005). The re-solve gives most of it: the S_env refinement alone
  // adds 0.01-0.07 dB. Session 2 measured no gain (LMSE 0.0124 -> 0.0127) before those stages.
  bool refine = true;
  RefinementOptions refinement;
  // Thin partial cast shadows (pole, post, reveal shadows 1-3 px wide) found by their sun/sky colour
  // after stage 7 (intrinsic/thin_shadows.h). Same session: shadow F1 0.9318 -> 0.9364 on the courtyard,
  // 0.9505 / 0.9379 / 0.8942 -> 0.9543 / 0.9439 / 0.9048 at proxy levels 0 / 1 / 3, relit PSNR within
  // -0.01 dB or better at every sun (docs/labelling.md, "Session 6").
  bool thin_shadows = true;
  ThinShadowOptions thin;
  // After stage 7, before the thin shadows: the lit gaps of a slat lattice's shadow
  // (intrinsic/lattice.h). Same session: shadow F1 0.9364 -> 0.9371 on the courtyard,
  // 0.9543 / 0.9439 / 0.9048 -> 0.9551 / 0.9440 / 0.9048 at proxy levels 0 / 1 / 3, relit PSNR within
  // -0.001 / +0.006 dB at every sun (docs/labelling.md, "Session 6: the pergola's slat lattice").
  LatticeLiftOptions lattice;
  // After the thin shadows: the reveal's shadow on a window's dark back face, from the back face's
  // own lit level (intrinsic/window_shadows.h). Same session: shadow F1 0.9410 -> 0.9426 on the courtyard,
  // 0.9588 / 0.9510 / 0.9089 -> 0.9601 / 0.9527 / 0.9102 at proxy levels 0 / 1 / 3, relit PSNR within
  // -0.001 / +0.005 dB at every sun (docs/labelling.md, "Session 7: window-reveal shadows").
  WindowShadowOptions window_shadows;
  BandEnvOptions band_env;  // per-pixel S_env on the boundary band, between stages 6 and 7
  CasterOptions caster;  // stage 8
  FusionOptions fusion;  // stage 8's fused caster (written to lighting.json: relight fuses the same way)
};

// Runs the stages and writes: out/proxy_colored.ply, out/envmap.exr, out/layers/<view>.exr,
// out/baselines/proxy_only/<view>.exr, out/lighting.json. Returns the lighting report.
nlohmann::json Decompose(const Scene& scene, const DecomposeOptions& options, const Progress& progress = Progress());

}  // namespace sunshift
