// The fusion's lit-ray vote (FuseCasters, FusionOptions::lit_vote) on a hand-made two-view case where
// every crossing is known: view A's caster is a flat sheet of 2 triangles per pixel, 1 m above the
// ground; view B sees the ground under it, one ray per B pixel going straight up through exactly
// one sheet triangle. The kept triangles are then checked against the rule computed by hand.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>
#include <tuple>
#include <vector>

#include "core/error.h"
#include "relight/caster.h"

namespace sunshift {
namespace {

constexpr int kA = 24;           // view A: kA × kA pixels, one sheet square of kCell per pixel
constexpr int kB = 2 * kA;       // view B: 2 × 2 pixels under each of A's
constexpr float kCell = 0.1f;    // metres
const Eigen::Vector3d kUp = Eigen::Vector3d::UnitZ();

// A's caster: the sheet z = 1 over [0, kA·kCell]², split along the anti-diagonal of each square.
ViewCaster Sheet() {
  ViewCaster c;
  c.shadow_mask = Mask(kA, kA, 1, 1);
  c.moved_to_light = Mask(kA, kA, 1);
  c.mesh.vertices.resize((kA + 1) * (kA + 1), 3);
  for (int y = 0; y <= kA; ++y)
    for (int x = 0; x <= kA; ++x) c.mesh.vertices.row(y * (kA + 1) + x) << x * kCell, y * kCell, 1.0f;
  c.mesh.triangles.resize(2 * kA * kA, 3);
  for (int y = 0; y < kA; ++y)
    for (int x = 0; x < kA; ++x) {
      const int v = y * (kA + 1) + x, t = 2 * (y * kA + x);
      c.mesh.triangles.row(t) << v, v + 1, v + kA + 1;
      c.mesh.triangles.row(t + 1) << v + 1, v + kA + 2, v + kA + 1;
      c.triangle_pixel.push_back(y * kA + x);
      c.triangle_pixel.push_back(y * kA + x);
    }
  return c;
}

// B's geometry: the ground under the sheet, pixel (i, j) at a point off the squares' diagonals.
PixelLighting Ground() {
  PixelLighting g;
  g.covered = Mask(kB, kB, 1, 1);
  g.position_world = Image(kB, kB, 3);
  g.normal_world = Image(kB, kB, 3);
  for (int j = 0; j < kB; ++j)
    for (int i = 0; i < kB; ++i) {
      g.position_world.at(i, j, 0) = (i + 0.3f) * 0.5f * kCell;
      g.position_world.at(i, j, 1) = (j + 0.35f) * 0.5f * kCell;
      g.normal_world.at(i, j, 2) = 1.0f;
    }
  return g;
}

Mesh GroundMesh() {
  Mesh m;
  m.vertices.resize(4, 3);
  m.vertices << 0, 0, 0, kA * kCell, 0, 0, kA * kCell, kA * kCell, 0, 0, kA * kCell, 0;
  m.triangles.resize(2, 3);
  m.triangles << 0, 1, 2, 0, 2, 3;
  return m;
}

// B's photographed v (seeded): mostly shadow under the sheet, a few lit pixels, so that many of A's
// 5×5 windows hold about ε = 3 votes. Its shadow mask is v < τ_s, as stage 8 makes it.
Image RandomVisibility(uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  Image v(kB, kB, 1);
  for (size_t p = 0; p < v.pixel_count(); ++p) v.values()[p] = u(rng) < 0.06f ? 0.8f + 0.2f * u(rng) : 0.75f * u(rng);
  return v;
}

Mask ShadowMaskOf(const Image& v) {
  Mask m(v.width(), v.height(), 1);
  for (size_t p = 0; p < v.pixel_count(); ++p) m.values()[p] = v.values()[p] < 0.8f;
  return m;
}

// A's pixel under B's pixel (i, j).
int PixelAbove(int i, int j) { return (j / 2) * kA + i / 2; }

struct Fusion {
  ViewCaster sheet = Sheet();
  ViewCaster empty;  // B has no caster of its own here
  PixelLighting a_geometry, b_geometry = Ground();
  RayTracer proxy{GroundMesh()};
  Image a_visibility{kA, kA, 1};
  Mask b_moved{kB, kB, 1};

  Fusion() {
    empty.shadow_mask = Mask(kB, kB, 1);
    empty.moved_to_light = Mask(kB, kB, 1);
    a_geometry.covered = Mask(kA, kA, 1);  // A's own pixels cast no rays: not covered
    a_geometry.position_world = Image(kA, kA, 3);
    a_geometry.normal_world = Image(kA, kA, 3);
  }

  // narrow_v_ramp / narrow_max_lit < 0: the defaults.
  Mesh Run(const Image& b_visibility, LitVote vote, FusionCounts* counts = nullptr, double narrow_max_lit = -1.0,
           double narrow_v_ramp = -1.0) {
    const Mask b_mask = ShadowMaskOf(b_visibility);
    empty.shadow_mask = b_mask;
    FusionOptions options;
    options.lit_vote = vote;
    if (narrow_max_lit >= 0.0) options.narrow_max_lit = narrow_max_lit;
    if (narrow_v_ramp >= 0.0) options.narrow_v_ramp = narrow_v_ramp;
    const std::vector<FusionView> views = {{a_geometry, sheet.shadow_mask, &a_visibility, &sheet.moved_to_light},
                                           {b_geometry, b_mask, &b_visibility, &b_moved}};
    return FuseCasters({&sheet, &empty}, views, proxy, kUp, kUp, options, counts);
  }
};

// Per A pixel, how many of its 2 triangles the fused mesh keeps (by the triangles' centroids).
std::vector<int> KeptPerPixel(const Mesh& fused) {
  std::vector<int> kept(kA * kA, 0);
  for (Eigen::Index t = 0; t < fused.triangles.rows(); ++t) {
    Eigen::Vector3f c = Eigen::Vector3f::Zero();
    for (int k = 0; k < 3; ++k) c += fused.vertices.row(fused.triangles(t, k)).transpose() / 3.0f;
    ++kept[static_cast<size_t>(std::floor(c.y() / kCell)) * kA + static_cast<size_t>(std::floor(c.x() / kCell))];
  }
  return kept;
}

// The rule by hand: per A pixel the weights of the lit B rays under it, summed over its 5×5
// window; more than ε = 3 and both its triangles go.
std::vector<int> ExpectedKept(const Image& b_visibility, LitVote vote) {
  FusionOptions options;
  options.lit_vote = vote;
  std::vector<double> votes(kA * kA, 0.0);
  for (int j = 0; j < kB; ++j)
    for (int i = 0; i < kB; ++i) {
      const float v = b_visibility.at(i, j);
      if (v >= 0.8f) votes[PixelAbove(i, j)] += LitRayWeight(v, options);
    }
  std::vector<int> kept(kA * kA, 0);
  for (int y = 0; y < kA; ++y)
    for (int x = 0; x < kA; ++x) {
      double sum = 0.0;
      for (int dy = -2; dy <= 2; ++dy)
        for (int dx = -2; dx <= 2; ++dx)
          if (x + dx >= 0 && x + dx < kA && y + dy >= 0 && y + dy < kA) sum += votes[(y + dy) * kA + x + dx];
      const double max_lit = vote == LitVote::kNarrow ? options.narrow_max_lit : options.max_lit_hits;
      kept[y * kA + x] = sum > max_lit + 1e-9 ? 0 : 2;
    }
  return kept;
}

TEST(CasterVote, LitRayWeightIsASmoothstepFromTauToOne) {
  FusionOptions continuous;
  continuous.lit_vote = LitVote::kContinuous;
  EXPECT_EQ(LitRayWeight(0.8, continuous), 0.0);
  EXPECT_EQ(LitRayWeight(0.5, continuous), 0.0);
  EXPECT_NEAR(LitRayWeight(0.9, continuous), 0.5, 1e-12);
  EXPECT_EQ(LitRayWeight(1.0, continuous), 1.0);
  EXPECT_EQ(LitRayWeight(1.3, continuous), 1.0);
  EXPECT_EQ(LitRayWeight(std::nan(""), continuous), 0.0);
  EXPECT_NEAR(LitRayWeight(0.81, continuous), 0.0072, 1e-4);  // 3t² − 2t³ at t = 0.05
  double last = 0.0;
  for (double v = 0.8; v <= 1.0; v += 0.01) {
    EXPECT_GE(LitRayWeight(v, continuous), last);
    last = LitRayWeight(v, continuous);
  }
  FusionOptions threshold;
  threshold.lit_vote = LitVote::kThreshold;
  EXPECT_EQ(FusionOptions().lit_vote, LitVote::kNarrow);  // the default since session 9
  EXPECT_EQ(LitRayWeight(0.81, threshold), 1.0);
}

// Off (kThreshold): the integer count of lit crossings it always was, whatever the lit pixels' v;
// on (kContinuous): the weighted sum. Both against the rule computed by hand.
TEST(CasterVote, BothVotesMatchTheRuleByHand) {
  Fusion f;
  const Image v = RandomVisibility(7);
  for (const LitVote vote : {LitVote::kThreshold, LitVote::kContinuous, LitVote::kNarrow}) {
    FusionCounts counts;
    const Mesh fused = f.Run(v, vote, &counts);
    const std::vector<int> want = ExpectedKept(v, vote);
    EXPECT_EQ(KeptPerPixel(fused), want);
    size_t kept = 0, lit = 0;
    for (const int k : want) kept += k;
    for (size_t p = 0; p < v.pixel_count(); ++p)  // a ray per lit pixel; on, v = τ_s exactly weighs 0 and fires none
      lit += vote == LitVote::kThreshold ? v.values()[p] >= 0.8f : v.values()[p] > 0.8f;
    EXPECT_EQ(fused.triangle_count(), kept);
    EXPECT_GT(counts.triangles_removed, 100u);  // the case exercises the vote
    EXPECT_GT(kept, 100u);
    EXPECT_EQ(counts.lit_rays, lit);
  }
  // Off: moving every lit pixel's v to 1 changes nothing.
  Image ones = v;
  for (size_t p = 0; p < ones.pixel_count(); ++p)
    if (ones.values()[p] >= 0.8f) ones.values()[p] = 1.0f;
  const Mesh a = f.Run(v, LitVote::kThreshold), b = f.Run(ones, LitVote::kThreshold);
  EXPECT_EQ(a.vertices, b.vertices);
  EXPECT_EQ(a.triangles, b.triangles);
  // On, with v binary (0 or 1), the two votes are the same.
  const Mesh c = f.Run(ones, LitVote::kContinuous);
  EXPECT_EQ(b.vertices, c.vertices);
  EXPECT_EQ(b.triangles, c.triangles);
  const Mesh c2 = f.Run(ones, LitVote::kNarrow);
  EXPECT_EQ(b.vertices, c2.vertices);
  EXPECT_EQ(b.triangles, c2.triangles);
  // Same input, same bytes.
  const Mesh d = f.Run(v, LitVote::kContinuous), e = f.Run(v, LitVote::kContinuous);
  EXPECT_EQ(d.vertices, e.vertices);
  EXPECT_EQ(d.triangles, e.triangles);
}

// One shadow pixel of B becoming lit (v 0.79 → 0.81): with the threshold vote it adds a whole
// crossing to 25 of A's windows and can remove 50 triangles; with the continuous vote it adds
// 0.007, and only a window already within 0.007 of ε can flip.
TEST(CasterVote, OnePixelCrossingTauMovesTheContinuousVoteByLittle) {
  Fusion f;
  const Image v = RandomVisibility(11);
  const Mesh base_threshold = f.Run(v, LitVote::kThreshold);
  const Mesh base_continuous = f.Run(v, LitVote::kContinuous);
  size_t max_threshold = 0, max_continuous = 0, sum_threshold = 0, sum_continuous = 0, trials = 0;
  for (int j = 8; j < kB - 8; j += 3)
    for (int i = 8; i < kB - 8; i += 3) {
      if (v.at(i, j) >= 0.8f) continue;
      Image before = v, after = v;
      before.at(i, j) = 0.79f;
      after.at(i, j) = 0.81f;
      const auto removed = [&](LitVote vote) {
        const Mesh a = f.Run(before, vote), b = f.Run(after, vote);
        EXPECT_GE(a.triangle_count(), b.triangle_count());  // more lit evidence never keeps more
        return a.triangle_count() - b.triangle_count();
      };
      const size_t t = removed(LitVote::kThreshold);
      max_threshold = std::max(max_threshold, t);
      sum_threshold += t;
      const size_t c = removed(LitVote::kContinuous);
      max_continuous = std::max(max_continuous, c);
      sum_continuous += c;
      ++trials;
    }
  std::printf("[ measured ] %zu pixels 0.79 -> 0.81: triangles removed, max / total: threshold %zu / %zu, "
              "continuous %zu / %zu\n",
              trials, max_threshold, sum_threshold, max_continuous, sum_continuous);
  ASSERT_GT(trials, 50u);
  EXPECT_GE(max_threshold, 10u);  // the threshold vote's failure this guards against
  EXPECT_LE(max_continuous, 4u);  // a window or two at most
  EXPECT_LT(4 * sum_continuous, sum_threshold);
  EXPECT_GT(base_threshold.triangle_count(), 0u);
  EXPECT_GT(base_continuous.triangle_count(), 0u);
}

// A removed small cluster (stage 8 moved its pixels to light) is full lit evidence with the
// threshold vote; with the continuous vote its pixels weigh 1 − size / min_cluster_pixels, so a
// cluster about to be kept (and to vote 0 as shadow) votes about 0 already.
TEST(CasterVote, RemovedClusterWeighsByItsSize) {
  Fusion f;
  Image v(kB, kB, 1, 0.1f);  // B all shadow...
  const Mask mask_all = ShadowMaskOf(v);
  Mask mask = mask_all, moved(kB, kB, 1);
  for (int j = 20; j < 23; ++j)
    for (int i = 20; i < 23; ++i) {  // ...but a 3×3 cluster stage 8 removed
      mask.at(i, j) = 0;
      moved.at(i, j) = 1;
    }
  const auto fused = [&](LitVote vote, int min_cluster_pixels) {
    FusionOptions options;
    options.lit_vote = vote;
    FusionView b{f.b_geometry, mask, &v, &moved, min_cluster_pixels};
    FusionCounts counts;
    FuseCasters({&f.sheet, &f.empty}, {{f.a_geometry, f.sheet.shadow_mask, &f.a_visibility, &f.sheet.moved_to_light}, b},
                f.proxy, kUp, kUp, options, &counts);
    EXPECT_EQ(counts.lit_rays, 9u);
    return counts.triangles_removed;
  };
  const size_t threshold = fused(LitVote::kThreshold, 12);
  EXPECT_GT(threshold, 0u);                               // 9 votes > ε around the cluster
  EXPECT_EQ(fused(LitVote::kContinuous, 0), threshold);   // no minimum given: full weight
  EXPECT_EQ(fused(LitVote::kContinuous, 12), 0u);         // 9 × (1 − 9/12) = 2.25 ≤ ε
  EXPECT_EQ(fused(LitVote::kContinuous, 1000), threshold);  // 9 × 0.991 > ε
}

TEST(CasterVote, NarrowWeightsAreSmoothstepsOverTheirRampsOnly) {
  FusionOptions narrow;
  narrow.lit_vote = LitVote::kNarrow;
  EXPECT_EQ(narrow.narrow_v_ramp, 0.0);  // the default: the step in v, as the threshold
  EXPECT_EQ(LitRayWeight(0.81, narrow), 1.0);
  EXPECT_EQ(LitRayWeight(0.79, narrow), 0.0);
  narrow.narrow_v_ramp = 0.05;
  EXPECT_EQ(LitRayWeight(0.8, narrow), 0.0);
  EXPECT_NEAR(LitRayWeight(0.825, narrow), 0.5, 1e-12);
  EXPECT_EQ(LitRayWeight(0.85, narrow), 1.0);  // full weight from τ_s + ramp: the threshold's evidence
  EXPECT_EQ(LitRayWeight(0.9, narrow), 1.0);
  EXPECT_EQ(LitRayWeight(std::nan(""), narrow), 0.0);
  EXPECT_NEAR(LitRayWeight(0.81, narrow), 0.104, 1e-12);  // 3t² − 2t³ at t = 0.2: a little, not a whole vote
  double last = 0.0;
  for (double v = 0.8; v <= 0.851; v += 0.001) {  // monotone and continuous: no step above 0.02 per 0.001
    EXPECT_GE(LitRayWeight(v, narrow), last);
    EXPECT_LE(LitRayWeight(v, narrow) - last, 0.05) << v;
    last = LitRayWeight(v, narrow);
  }
  narrow.narrow_v_ramp = 0.0;  // no ramp: the threshold's step
  EXPECT_EQ(LitRayWeight(0.8, narrow), 1.0);
  EXPECT_EQ(LitRayWeight(0.79, narrow), 0.0);
  // Removed clusters: full weight below (1 − ramp) · m, 0 at m (where the cluster is kept).
  narrow.narrow_cluster_ramp = 0.25;
  EXPECT_EQ(RemovedClusterWeight(9, 12, narrow), 1.0);
  EXPECT_EQ(RemovedClusterWeight(12, 12, narrow), 0.0);
  EXPECT_NEAR(RemovedClusterWeight(70, 80, narrow), 0.5, 1e-12);
  EXPECT_NEAR(RemovedClusterWeight(79, 80, narrow), 3 * 0.05 * 0.05 - 2 * 0.05 * 0.05 * 0.05, 1e-12);
  EXPECT_EQ(RemovedClusterWeight(9, 0, narrow), 1.0);  // no minimum given
  narrow.narrow_cluster_ramp = 0.0;
  EXPECT_EQ(RemovedClusterWeight(11, 12, narrow), 1.0);
  FusionOptions continuous, threshold;
  continuous.lit_vote = LitVote::kContinuous;
  EXPECT_NEAR(RemovedClusterWeight(9, 12, continuous), 0.25, 1e-12);
  EXPECT_EQ(RemovedClusterWeight(9, 12, threshold), 1.0);
}

// The narrow vote keeps the threshold's evidence away from τ_s: on a view whose lit pixels mostly
// have v = 1 (99.5 % on the courtyard at L0), the narrow vote removes about what the threshold
// removes, where the continuous vote loses the evidence of every lit pixel below v = 1; and one
// pixel crossing τ_s (v 0.79 → 0.81) still moves it by a little.
TEST(CasterVote, NarrowVoteKeepsTheThresholdsEvidenceAndIsContinuous) {
  Fusion f;
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  Image v(kB, kB, 1);
  for (size_t p = 0; p < v.pixel_count(); ++p) {
    const float r = u(rng);
    v.values()[p] = r < 0.05f ? 1.0f : r < 0.07f ? 0.8f + 0.2f * u(rng) : 0.75f * u(rng);
  }
  constexpr double kRamp = 0.05;  // a v ramp (the default, 0, is the step: no continuity in v to test)
  FusionCounts t, c, n;
  f.Run(v, LitVote::kThreshold, &t);
  f.Run(v, LitVote::kContinuous, &c);
  f.Run(v, LitVote::kNarrow, &n, -1.0, kRamp);
  std::printf("[ measured ] triangles removed: threshold %zu, continuous %zu, narrow %zu\n", t.triangles_removed,
              c.triangles_removed, n.triangles_removed);
  ASSERT_GT(t.triangles_removed, 100u);
  const double lost_continuous = double(t.triangles_removed) - double(c.triangles_removed);
  const double lost_narrow = std::abs(double(t.triangles_removed) - double(n.triangles_removed));
  EXPECT_GT(lost_continuous, 0.0);
  EXPECT_LT(3.0 * lost_narrow, lost_continuous);  // most of the continuous vote's loss is kept
  // With the drop level at 3.5, the full-weight windows decide as with the threshold (any level in
  // [3, 4) does), but their integer sums sit 0.5 from it instead of on it.
  FusionCounts n35;
  f.Run(v, LitVote::kNarrow, &n35, 3.5, kRamp);
  EXPECT_LT(3.0 * std::abs(double(t.triangles_removed) - double(n35.triangles_removed)), lost_continuous);
  size_t sum_threshold = 0, sum_narrow = 0, sum_narrow35 = 0, max_narrow35 = 0, trials = 0;
  for (int j = 8; j < kB - 8; j += 3)
    for (int i = 8; i < kB - 8; i += 3) {
      if (v.at(i, j) >= 0.8f) continue;
      Image before = v, after = v;
      before.at(i, j) = 0.79f;
      after.at(i, j) = 0.81f;
      const auto removed = [&](LitVote vote, double max_lit) {
        const Mesh a = f.Run(before, vote, nullptr, max_lit, kRamp), b = f.Run(after, vote, nullptr, max_lit, kRamp);
        EXPECT_GE(a.triangle_count(), b.triangle_count());
        return a.triangle_count() - b.triangle_count();
      };
      sum_threshold += removed(LitVote::kThreshold, -1.0);
      sum_narrow += removed(LitVote::kNarrow, 3.0);
      const size_t k = removed(LitVote::kNarrow, 3.5);
      sum_narrow35 += k;
      max_narrow35 = std::max(max_narrow35, k);
      ++trials;
    }
  std::printf("[ measured ] %zu pixels 0.79 -> 0.81: triangles removed in total: threshold %zu, narrow (drop at 3) "
              "%zu, narrow (drop at 3.5) %zu (max %zu)\n",
              trials, sum_threshold, sum_narrow, sum_narrow35, max_narrow35);
  ASSERT_GT(trials, 50u);
  EXPECT_GT(sum_threshold, 20u);
  // A drop level of 3 leaves every window of exactly 3 whole votes on the edge: the 0.1 of a
  // pixel just above τ_s flips it as a whole vote would (the same count here).
  EXPECT_GT(2 * sum_narrow, sum_threshold);
  // At 3.5, a pixel crossing τ_s moves the decision a little.
  EXPECT_LT(5 * sum_narrow35, sum_threshold);
  EXPECT_LE(max_narrow35, 4u);
  // The default (no v ramp): a pixel crossing τ_s is a whole vote, as with the threshold.
  size_t sum_default = 0;
  for (int j = 8; j < kB - 8; j += 3)
    for (int i = 8; i < kB - 8; i += 3) {
      if (v.at(i, j) >= 0.8f) continue;
      Image before = v, after = v;
      before.at(i, j) = 0.79f;
      after.at(i, j) = 0.81f;
      sum_default += f.Run(before, LitVote::kNarrow).triangle_count() - f.Run(after, LitVote::kNarrow).triangle_count();
    }
  EXPECT_EQ(sum_default, sum_threshold);
}

// A removed cluster under the narrow vote: full evidence unless near the size threshold, and
// about none just below it (continuous with the kept cluster's 0).
TEST(CasterVote, NarrowVoteWeighsOnlyClustersNearTheSizeThreshold) {
  Fusion f;
  Image v(kB, kB, 1, 0.1f);
  Mask mask = ShadowMaskOf(v), moved(kB, kB, 1);
  for (int j = 20; j < 23; ++j)
    for (int i = 20; i < 23; ++i) {
      mask.at(i, j) = 0;
      moved.at(i, j) = 1;
    }
  const auto fused = [&](LitVote vote, int min_cluster_pixels) {
    FusionOptions options;
    options.lit_vote = vote;
    FusionView b{f.b_geometry, mask, &v, &moved, min_cluster_pixels};
    FusionCounts counts;
    FuseCasters({&f.sheet, &f.empty}, {{f.a_geometry, f.sheet.shadow_mask, &f.a_visibility, &f.sheet.moved_to_light}, b},
                f.proxy, kUp, kUp, options, &counts);
    return counts.triangles_removed;
  };
  const size_t threshold = fused(LitVote::kThreshold, 12);
  EXPECT_GT(threshold, 0u);
  EXPECT_EQ(fused(LitVote::kContinuous, 12), 0u);  // session 8's loss: 9 × 0.25 ≤ ε
  EXPECT_EQ(fused(LitVote::kNarrow, 12), threshold);  // 9 ≤ 0.75 × 12: full weight
  // 9 × smoothstep(0.4) = 3.17 > ε only in the windows that hold the whole cluster.
  EXPECT_GT(fused(LitVote::kNarrow, 10), 0u);
  EXPECT_LT(fused(LitVote::kNarrow, 10), threshold);
  EXPECT_EQ(fused(LitVote::kNarrow, 9), 0u);  // at the minimum (a 9-px cluster would be kept): 0
}

TEST(CasterVote, NarrowVoteRefusesBadParameters) {
  Fusion f;
  const Image v = RandomVisibility(3);
  const Mask mask = ShadowMaskOf(v);
  for (const auto& [v_ramp, cluster_ramp, max_lit] :
       {std::tuple{-0.1, 0.25, 3.0}, std::tuple{0.05, 1.5, 3.0}, std::tuple{0.05, 0.25, -1.0},
        std::tuple{std::nan(""), 0.25, 3.0}, std::tuple{0.05, 0.25, HUGE_VAL}}) {
    FusionOptions options;
    options.lit_vote = LitVote::kNarrow;
    options.narrow_v_ramp = v_ramp;
    options.narrow_cluster_ramp = cluster_ramp;
    options.narrow_max_lit = max_lit;
    EXPECT_FALSE(NarrowVoteValid(options));
    EXPECT_THROW(FuseCasters({&f.sheet, &f.empty},
                             {{f.a_geometry, f.sheet.shadow_mask, &f.a_visibility, &f.sheet.moved_to_light},
                              {f.b_geometry, mask, &v, &f.b_moved}},
                             f.proxy, kUp, kUp, options),
                 Error);
  }
  EXPECT_TRUE(NarrowVoteValid(FusionOptions()));
}

TEST(CasterVote, ContinuousVoteNeedsEachViewsVisibility) {
  Fusion f;
  const Image v = RandomVisibility(3);
  const Mask mask = ShadowMaskOf(v);
  FusionOptions options;
  options.lit_vote = LitVote::kContinuous;
  EXPECT_THROW(FuseCasters({&f.sheet, &f.empty}, {{f.a_geometry, f.sheet.shadow_mask}, {f.b_geometry, mask}}, f.proxy,
                           kUp, kUp, options),
               InternalError);
  const Image wrong(kB - 1, kB, 1);
  EXPECT_THROW(FuseCasters({&f.sheet, &f.empty},
                           {{f.a_geometry, f.sheet.shadow_mask, &f.a_visibility, &f.sheet.moved_to_light},
                            {f.b_geometry, mask, &wrong, &f.b_moved}},
                           f.proxy, kUp, kUp, options),
               Error);
}

}  // namespace
}  // namespace sunshift
