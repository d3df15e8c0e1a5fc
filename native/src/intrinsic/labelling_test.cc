#include "intrinsic/labelling.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <iostream>
#include <limits>
#include <map>
#include <random>

#include "core/error.h"
#include "intrinsic/segmentation.h"

namespace sunshift {
namespace {

// ---- Exact minimisation ---------------------------------------------------------------------

double BruteForceMinimum(const BinaryEnergy& energy) {
  const int n = static_cast<int>(energy.unary.size());
  double best = std::numeric_limits<double>::infinity();
  std::vector<uint8_t> labels(n);
  for (uint32_t code = 0; code < (1u << n); ++code) {
    for (int s = 0; s < n; ++s) labels[s] = (code >> s) & 1u;
    best = std::min(best, EvaluateEnergy(energy, labels));
  }
  return best;
}

BinaryEnergy RandomSubmodularEnergy(std::mt19937* rng, int n) {
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::uniform_int_distribution<int> node(0, n - 1);
  BinaryEnergy e;
  for (int s = 0; s < n; ++s) e.unary.push_back({u(*rng), u(*rng)});
  // Sometimes integer costs: many ties, the hard case for picking a consistent cut.
  const bool integer = u(*rng) < 0.3;
  const int terms = n > 1 ? std::uniform_int_distribution<int>(0, 3 * n)(*rng) : 0;
  for (int i = 0; i < terms; ++i) {
    PairwiseTerm term;
    term.s = node(*rng);
    do term.t = node(*rng);
    while (term.t == term.s);
    for (auto& row : term.cost)
      for (double& c : row) c = integer ? std::floor(3 * u(*rng)) : u(*rng);
    // Make it submodular by raising an off-diagonal cost where needed.
    const double deficit = term.cost[0][0] + term.cost[1][1] - term.cost[0][1] - term.cost[1][0];
    if (deficit > 0) term.cost[0][1] += deficit;
    e.pairwise.push_back(term);
  }
  return e;
}

TEST(LabelMinCut, EqualsBruteForceOnRandomGraphs) {
  std::mt19937 rng(2015);
  double worst = 0;
  for (int trial = 0; trial < 400; ++trial) {
    const int n = 1 + trial % 12;
    const BinaryEnergy e = RandomSubmodularEnergy(&rng, n);
    double minimum = 0;
    const std::vector<uint8_t> labels = MinimizeSubmodular(e, &minimum);
    const double brute = BruteForceMinimum(e);
    EXPECT_NEAR(minimum, brute, 1e-9) << "trial " << trial << ", " << n << " nodes";
    EXPECT_NEAR(EvaluateEnergy(e, labels), minimum, 1e-12);
    worst = std::max(worst, std::abs(minimum - brute));
  }
  std::cout << "min cut vs brute force, 400 graphs of 1-12 nodes: max |ΔE| = " << worst << "\n";
}

TEST(LabelMinCut, TiesGoToLight) {
  // No evidence anywhere: every labelling costs the same; the cut leaves everything on label 1.
  BinaryEnergy e;
  e.unary.assign(4, {0.5, 0.5});
  e.pairwise.push_back({0, 1, {{0.2, 0.8}, {0.8, 0.2}}});
  const std::vector<uint8_t> labels = MinimizeSubmodular(e);
  for (uint8_t l : labels) EXPECT_EQ(l, 1);
}

TEST(LabelMinCut, RejectsNonSubmodularTerms) {
  BinaryEnergy e;
  e.unary.assign(2, {0, 0});
  e.pairwise.push_back({0, 1, {{1, 0}, {0, 1}}});  // favours different labels
  EXPECT_FALSE(IsSubmodular(e.pairwise[0]));
  EXPECT_THROW(MinimizeSubmodular(e), InternalError);
}

// ---- Sample aggregation ---------------------------------------------------------------------

Segmentation TwoHalves(int w, int h) {
  Segmentation seg;
  seg.labels.Resize(w, h, 1);
  seg.count = 2;
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) seg.labels.at(x, y) = x < w / 2 ? 0 : 1;
  return seg;
}

TEST(LabelSamples, MediansExcludeTheBorder) {
  Segmentation seg = TwoHalves(20, 10);
  seg.labels.at(19, 9) = -1;  // one excluded pixel
  // Segment 0 spans x = 0..9; with border 3 only x <= 6 is at least 4 px from x = 10.
  std::vector<Eigen::Vector2i> pixels = {{1, 4}, {3, 5}, {6, 5}, {7, 5}, {9, 1}, {19, 9}, {2, 2}};
  std::vector<Eigen::Vector3f> r0 = {{1, 10, 0},      {5, 20, 0}, {3, 30, 0}, {100, 100, 100},
                                     {100, 100, 100}, {1, 1, 1},  {0, 0, 0}};
  std::vector<Eigen::Vector3f> r1 = r0;
  r1[6] = {std::numeric_limits<float>::quiet_NaN(), 0, 0};
  const SegmentReflectances out = AggregateSamples(seg, pixels, r0, r1, 3);
  ASSERT_EQ(out.known.size(), 2u);
  EXPECT_EQ(out.sample_count[0], 3);  // (1,4), (3,5), (6,5)
  EXPECT_EQ(out.sample_count[1], 0);
  EXPECT_EQ(out.known[0], 1);
  EXPECT_EQ(out.known[1], 0);
  EXPECT_EQ(out.dropped_border, 2);     // (7,5), (9,1)
  EXPECT_EQ(out.dropped_excluded, 1);   // (19,9)
  EXPECT_EQ(out.dropped_nonfinite, 1);  // (2,2)
  EXPECT_FLOAT_EQ(out.r0[0][0], 3.0f);  // median of 1, 5, 3
  EXPECT_FLOAT_EQ(out.r0[0][1], 20.0f);
  EXPECT_FLOAT_EQ(out.r1[0][0], 3.0f);

  // An even count takes the mean of the two middle values; border 0 keeps everything inside.
  const SegmentReflectances even =
      AggregateSamples(seg, {{0, 0}, {1, 0}, {2, 0}, {9, 9}}, {{1, 0, 0}, {2, 0, 0}, {4, 0, 0}, {8, 0, 0}},
                       {{1, 0, 0}, {2, 0, 0}, {4, 0, 0}, {8, 0, 0}}, 0);
  EXPECT_EQ(even.sample_count[0], 4);
  EXPECT_FLOAT_EQ(even.r0[0][0], 3.0f);
}

TEST(LabelSamples, BadInputsThrow) {
  const Segmentation seg = TwoHalves(20, 10);
  EXPECT_THROW(AggregateSamples(seg, {{1, 1}}, {}, {}), Error);
  EXPECT_THROW(AggregateSamples(seg, {{20, 1}}, {{1, 1, 1}}, {{1, 1, 1}}), Error);
  EXPECT_THROW(AggregateSamples(seg, {{1, -1}}, {{1, 1, 1}}, {{1, 1, 1}}), Error);
  EXPECT_THROW(AggregateSamples(seg, {}, {}, {}, -1), Error);
}

TEST(LabelDistance, RelativeL1) {
  const Eigen::Vector3f a(0.2f, 0.4f, 0.1f), b(0.4f, 0.2f, 0.1f);
  EXPECT_FLOAT_EQ(ReflectanceDistance(a, a), 0.0f);
  EXPECT_NEAR(ReflectanceDistance(a, b, 1e-9f), 2 * std::log(2.0f), 1e-5f);
  // Scale invariant: a dark pair is as far apart as the same pair ten times brighter.
  EXPECT_NEAR(ReflectanceDistance(a * 0.1f, b * 0.1f, 1e-9f), ReflectanceDistance(a, b, 1e-9f), 1e-5f);
  EXPECT_FLOAT_EQ(ReflectanceDistance(a, b), ReflectanceDistance(b, a));
  EXPECT_TRUE(std::isfinite(ReflectanceDistance(Eigen::Vector3f(-1, 0, 0), a)));
}

// ---- The labelling graph on hand-made segments ---------------------------------------------

// n segments in a row (each adjacent to the next), given R(0), R(1); histograms all equal.
struct Chain {
  Segmentation seg;
  std::vector<SegmentStats> stats;
  SegmentReflectances refl;
};

Chain MakeChain(const std::vector<Eigen::Vector3f>& r0, const std::vector<Eigen::Vector3f>& r1) {
  const int n = static_cast<int>(r0.size());
  Chain c;
  c.seg.labels.Resize(10 * n, 10, 1);
  c.seg.count = n;
  for (int y = 0; y < 10; ++y)
    for (int x = 0; x < 10 * n; ++x) c.seg.labels.at(x, y) = x / 10;
  c.stats.resize(n);
  for (int s = 0; s < n; ++s) {
    c.stats[s].pixel_count = 100;
    c.stats[s].centroid_px = Eigen::Vector2f(10 * s + 4.5f, 4.5f);
    if (s > 0) c.stats[s].neighbours.push_back(s - 1);
    if (s + 1 < n) c.stats[s].neighbours.push_back(s + 1);
    c.stats[s].histogram.assign(30, 0.1f);
  }
  c.refl.r0 = r0;
  c.refl.r1 = r1;
  c.refl.sample_count.assign(n, 10);
  c.refl.known.assign(n, 1);
  return c;
}

// Image model: R(0) = I / S_env, R(1) = I / (S_sun + S_env), with I = A·(v·S_sun + S_env).
const Eigen::Vector3f kSun(0.80f, 0.75f, 0.65f);
const Eigen::Vector3f kEnv(0.18f, 0.20f, 0.26f);

void Candidates(const Eigen::Vector3f& albedo, bool lit, Eigen::Vector3f* r0, Eigen::Vector3f* r1) {
  const Eigen::Vector3f image = albedo.cwiseProduct((lit ? 1.0f : 0.0f) * kSun + kEnv);
  *r0 = image.cwiseQuotient(kEnv);
  *r1 = image.cwiseQuotient(kSun + kEnv);
}

TEST(LabelGraph, UnaryFollowsEq38To311AndCutIsExact) {
  // 12 segments of one albedo: 0-5 lit, 6-11 in shadow, with a little per-segment variation.
  std::vector<Eigen::Vector3f> r0(12), r1(12);
  for (int s = 0; s < 12; ++s) {
    const float jitter = 1.0f + 0.01f * ((s * 7) % 5 - 2);
    Candidates(Eigen::Vector3f(0.45f, 0.40f, 0.35f) * jitter, s < 6, &r0[s], &r1[s]);
  }
  const Chain c = MakeChain(r0, r1);
  LabellingOptions options;
  options.segments_per_partner = 1;  // the thesis' fixed k = 5, even on 12 segments
  const ShadowEnergy graph = BuildShadowEnergy(c.seg, c.stats, c.refl, options);
  EXPECT_EQ(graph.k, 5);
  for (int s = 0; s < 12; ++s)
    EXPECT_EQ(graph.decisions[s], s < 6 ? UnaryDecision::kLight : UnaryDecision::kShadow) << s;
  // Eq. 3.10/3.11 as costs: the preferred label costs 1 − l₁ = 0, the other 1 − l₀ = 1.
  EXPECT_DOUBLE_EQ(graph.energy.unary[0][1], 0.0);
  EXPECT_DOUBLE_EQ(graph.energy.unary[0][0], 1.0);
  EXPECT_DOUBLE_EQ(graph.energy.unary[11][0], 0.0);
  EXPECT_DOUBLE_EQ(graph.energy.unary[11][1], 1.0);
  // Strong edges (k = 5 best min(D00, D11)) stay inside each half.
  EXPECT_GT(graph.strong_edges, 0);
  for (size_t e = 0; e < graph.energy.pairwise.size(); ++e) {
    const PairwiseTerm& t = graph.energy.pairwise[e];
    EXPECT_TRUE(IsSubmodular(t));
    if (graph.informative[e] && t.cost[0][0] == 0.0) {
      EXPECT_EQ(t.s < 6, t.t < 6) << t.s << "-" << t.t;
    }
  }
  // Equal histograms: every chain neighbour is a weak edge (cost 0.2 equal, 0.8 different).
  EXPECT_EQ(graph.weak_edges, 11);
  double minimum = 0;
  MinimizeSubmodular(graph.energy, &minimum);
  EXPECT_NEAR(minimum, BruteForceMinimum(graph.energy), 1e-9);

  const ShadowLabelling result = LabelShadows(c.seg, c.stats, c.refl, options);
  EXPECT_EQ(result.status, LabellingStatus::kLabelled);
  EXPECT_EQ(result.unary_decided, 12);
  EXPECT_EQ(result.unary_light, 6);
  EXPECT_EQ(result.unary_shadow, 6);
  for (int s = 0; s < 12; ++s) EXPECT_EQ(result.labels[s], s < 6 ? 1 : 0);
  // Energy: unaries 0, strong edges 0, weak edges 10 × 0.2 + 1 × 0.8 (the cut at 5|6).
  EXPECT_NEAR(result.energy, 10 * 0.2 + 0.8, 1e-9);
  EXPECT_FLOAT_EQ(result.pixel_labels.at(5, 5), 1.0f);
  EXPECT_FLOAT_EQ(result.pixel_labels.at(115, 5), 0.0f);
}

TEST(LabelGraph, LocalFallbackDecidesWhenGlobalPartnersAreAmbiguous) {
  // Segment 0 is lit; segment 1 next to it is its shadowed twin (D10 = 0, D01 = 2 ln ρ). Far away
  // (20+ px) a crowd 2..8 whose candidates are close to both of segment 0's hypotheses (not
  // physical: R(1) > R(0); it only serves to make the global k best ambiguous).
  std::vector<Eigen::Vector3f> r0(9), r1(9);
  const Eigen::Vector3f albedo(0.4f, 0.4f, 0.4f);
  Candidates(albedo, true, &r0[0], &r1[0]);
  Candidates(albedo, false, &r0[1], &r1[1]);
  for (int s = 2; s < 9; ++s) {
    r0[s] = r1[0] * (1.0f + 0.005f * s);  // D10(0, s) ≈ 0.015 s
    r1[s] = r0[0] * (1.0f + 0.005f * s);  // D01(0, s) ≈ 0.015 s
  }
  Chain c = MakeChain(r0, r1);
  LabellingOptions options;
  options.k = 3;
  options.segments_per_partner = 1;
  // Globally: H1 = 0 + D10(0,2) + D10(0,3), H0 = D01(0,2..4): H1 / (H0 + H1) ≈ 0.4, no decision.
  options.local_radius = 0.0;
  EXPECT_EQ(BuildShadowEnergy(c.seg, c.stats, c.refl, options).decisions[0], UnaryDecision::kEqual);
  // Image 90×10: radius 0.12 × 90.6 = 10.9 px reaches segment 1 only; H'0 = 2 ln ρ ≫ H0 + H1,
  // H'1 = 0: eq. 3.12 gives (H1 + H'1) / (H0 + H1 + H'0 + H'1) ≈ 0.01 < τ₁.
  options.local_radius = 0.12;
  EXPECT_EQ(BuildShadowEnergy(c.seg, c.stats, c.refl, options).decisions[0], UnaryDecision::kLightLocal);
}

TEST(LabelGraph, BadInputsThrow) {
  std::vector<Eigen::Vector3f> r(3, Eigen::Vector3f::Constant(0.3f));
  Chain c = MakeChain(r, r);
  LabellingOptions bad;
  bad.lp = 0.1;  // l_p < l_np: the weak term would favour different labels
  EXPECT_THROW(BuildShadowEnergy(c.seg, c.stats, c.refl, bad), Error);
  LabellingOptions bad_k;
  bad_k.k = 0;
  EXPECT_THROW(BuildShadowEnergy(c.seg, c.stats, c.refl, bad_k), Error);
  // k adapts to the segment count: 3 segments, one partner each.
  EXPECT_EQ(BuildShadowEnergy(c.seg, c.stats, c.refl).k, 1);
  c.stats.pop_back();
  EXPECT_THROW(LabelShadows(c.seg, c.stats, c.refl), Error);
}

// ---- Synthetic scenes through the whole chain ----------------------------------------------

struct Scene {
  Image image;
  ImageI shadow;  // 1 in shadow
  std::vector<Eigen::Vector2i> samples;
  std::vector<Eigen::Vector3f> r0, r1;
};

struct SceneOptions {
  float noise = 0.01f;            // relative, on the albedo texture and on the image
  int penumbra_px = 0;            // visibility ramps from 0 to 1 over this many pixels inside the rectangle
  float sun_gradient = 0.0f;      // S_sun scaled by 1 ± this across the image (varying n · ω)
  float outlier_fraction = 0.0f;  // samples whose R(0), R(1) come from a random pixel (reprojection errors)
};

// Ground of the given albedo stripes (vertical, equal widths) with a texture, an optional shadow
// rectangle, image noise; samples every 2 px with R(0) = I / S_env, R(1) = I / (S_sun + S_env) from
// the known S_sun and S_env. Truth: shadow where v < 0.5.
Scene MakeScene(int w, int h, const std::vector<Eigen::Vector3f>& albedos, Eigen::Vector4i shadow_rect, bool all_shadow,
                unsigned seed, const SceneOptions& options = {}) {
  std::mt19937 rng(seed);
  std::normal_distribution<float> noise(0.0f, options.noise);
  Scene s;
  s.image.Resize(w, h, 3);
  s.shadow.Resize(w, h, 1, 0);
  Image sun(w, h, 3);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      float v = 1.0f;
      if (all_shadow) {
        v = 0.0f;
      } else if (x >= shadow_rect[0] && x < shadow_rect[2] && y >= shadow_rect[1] && y < shadow_rect[3]) {
        const int depth =
            std::min({x - shadow_rect[0], shadow_rect[2] - 1 - x, y - shadow_rect[1], shadow_rect[3] - 1 - y});
        v = options.penumbra_px > 0 ? std::max(0.0f, 1.0f - (depth + 0.5f) / options.penumbra_px) : 0.0f;
      }
      s.shadow.at(x, y) = v < 0.5f;
      const Eigen::Vector3f sun_shading = kSun * (1.0f + options.sun_gradient * (2.0f * x / w - 1.0f));
      for (int c = 0; c < 3; ++c) sun.at(x, y, c) = sun_shading[c];
      const Eigen::Vector3f albedo = albedos[x * albedos.size() / w] * (1.0f + noise(rng));
      const Eigen::Vector3f shading = v * sun_shading + kEnv;
      for (int c = 0; c < 3; ++c) s.image.at(x, y, c) = albedo[c] * shading[c] * (1.0f + noise(rng));
    }
  std::uniform_real_distribution<float> unit(0.0f, 1.0f);
  std::uniform_int_distribution<int> rx(0, w - 1), ry(0, h - 1);
  for (int y = 0; y < h; y += 2)
    for (int x = 0; x < w; x += 2) {
      int ix = x, iy = y;
      if (unit(rng) < options.outlier_fraction) ix = rx(rng), iy = ry(rng);
      const Eigen::Vector3f image(s.image.at(ix, iy, 0), s.image.at(ix, iy, 1), s.image.at(ix, iy, 2));
      const Eigen::Vector3f sun_shading(sun.at(ix, iy, 0), sun.at(ix, iy, 1), sun.at(ix, iy, 2));
      s.samples.emplace_back(x, y);
      s.r0.push_back(image.cwiseQuotient(kEnv));
      s.r1.push_back(image.cwiseQuotient(sun_shading + kEnv));
    }
  return s;
}

// Majority ground-truth label per segment (1 = shadow).
std::vector<int> TruthPerSegment(const Segmentation& seg, const ImageI& shadow) {
  std::vector<int> shadowed(seg.count, 0), total(seg.count, 0);
  for (size_t i = 0; i < shadow.pixel_count(); ++i) {
    const int s = seg.labels.data()[i];
    if (s < 0) continue;
    shadowed[s] += shadow.data()[i];
    ++total[s];
  }
  std::vector<int> truth(seg.count);
  for (int s = 0; s < seg.count; ++s) truth[s] = 2 * shadowed[s] > total[s];
  return truth;
}

// Segment-level F1 of the shadow class; unlabelled segments count as misses.
double ShadowF1(const std::vector<int8_t>& labels, const std::vector<int>& truth) {
  int tp = 0, fp = 0, fn = 0;
  for (size_t s = 0; s < truth.size(); ++s) {
    const bool predicted = labels[s] == 0;
    if (predicted && truth[s]) ++tp;
    if (predicted && !truth[s]) ++fp;
    if (!predicted && truth[s]) ++fn;
  }
  return tp ? 2.0 * tp / (2.0 * tp + fp + fn) : (fp + fn == 0 ? 1.0 : 0.0);
}

struct Pipeline {
  Segmentation seg;
  std::vector<SegmentStats> stats;
  SegmentReflectances refl;
  ShadowLabelling result;
};

Pipeline Label(const Scene& scene, bool slic, const std::vector<int>& drop_segments = {}) {
  Pipeline r;
  r.seg = slic ? SlicSegment(scene.image, Mask()) : MeanShiftSegment(scene.image, Mask());
  r.stats = ComputeSegmentStats(r.seg, scene.image);
  std::vector<Eigen::Vector2i> samples;
  std::vector<Eigen::Vector3f> r0, r1;
  for (size_t i = 0; i < scene.samples.size(); ++i) {
    const int s = r.seg.labels.at(scene.samples[i].x(), scene.samples[i].y());
    if (std::find(drop_segments.begin(), drop_segments.end(), s) != drop_segments.end()) continue;
    samples.push_back(scene.samples[i]);
    r0.push_back(scene.r0[i]);
    r1.push_back(scene.r1[i]);
  }
  r.refl = AggregateSamples(r.seg, samples, r0, r1);
  r.result = LabelShadows(r.seg, r.stats, r.refl);
  return r;
}

const std::vector<Eigen::Vector3f> kFlat = {{0.45f, 0.40f, 0.35f}};
const std::vector<Eigen::Vector3f> kStripes = {{0.45f, 0.40f, 0.35f}, {0.25f, 0.30f, 0.20f}, {0.60f, 0.55f, 0.60f}};

TEST(LabelScene, RecoversARectangularShadow) {
  for (const auto& albedos : {kFlat, kStripes})
    for (bool slic : {true, false}) {
      const Scene scene = MakeScene(320, 240, albedos, {60, 80, 260, 200}, false, 3);
      const Pipeline r = Label(scene, slic);
      const double f1 = ShadowF1(r.result.labels, TruthPerSegment(r.seg, scene.shadow));
      std::cout << (slic ? "SLIC" : "mean-shift") << ", " << albedos.size() << " albedo(s): " << r.seg.count
                << " segments, F1 " << f1 << "; " << r.result.message << "\n";
      EXPECT_EQ(r.result.status, LabellingStatus::kLabelled);
      EXPECT_GE(f1, 0.98);
      // Pixel level too: the shadow rectangle comes back.
      int wrong = 0, total = 0;
      for (size_t i = 0; i < scene.shadow.pixel_count(); ++i) {
        ++total;
        wrong += r.result.pixel_labels.data()[i] != (scene.shadow.data()[i] ? 0.0f : 1.0f);
      }
      EXPECT_LE(static_cast<double>(wrong) / total, 0.02);
    }
}

// Penumbra slivers have no interior samples and a colour unlike both sides: they stay unlabelled
// (left to the matting of stage 6), so this scores the labelled part and bounds the rest.
TEST(LabelScene, RecoversAShadowWithPenumbraNoiseAndOutliers) {
  SceneOptions hard;
  hard.noise = 0.03f;
  hard.penumbra_px = 4;
  hard.sun_gradient = 0.2f;
  hard.outlier_fraction = 0.1f;
  for (bool slic : {true, false}) {
    const Scene scene = MakeScene(320, 240, kStripes, {60, 80, 260, 200}, false, 8, hard);
    const Pipeline r = Label(scene, slic);
    const std::vector<int> truth = TruthPerSegment(r.seg, scene.shadow);
    std::vector<int8_t> labelled_labels;
    std::vector<int> labelled_truth;
    for (int s = 0; s < r.seg.count; ++s)
      if (r.result.labels[s] >= 0) {
        labelled_labels.push_back(r.result.labels[s]);
        labelled_truth.push_back(truth[s]);
      }
    const double f1 = ShadowF1(labelled_labels, labelled_truth);
    int tp = 0, fp = 0, fn = 0, unlabelled = 0;
    for (size_t i = 0; i < scene.shadow.pixel_count(); ++i) {
      const float l = r.result.pixel_labels.data()[i];
      const bool truth_shadow = scene.shadow.data()[i];
      if (l == 0.5f) {
        ++unlabelled;
        continue;
      }
      tp += l == 0.0f && truth_shadow;
      fp += l == 0.0f && !truth_shadow;
      fn += l == 1.0f && truth_shadow;
    }
    const double pixel_f1 = 2.0 * tp / (2.0 * tp + fp + fn);
    const double unlabelled_fraction = static_cast<double>(unlabelled) / scene.shadow.pixel_count();
    std::cout << (slic ? "SLIC" : "mean-shift") << ", hard scene: " << r.seg.count << " segments, F1 of the "
              << labelled_labels.size() << " labelled " << f1 << ", pixel F1 " << pixel_f1 << ", "
              << 100 * unlabelled_fraction << " % pixels unlabelled; " << r.result.message << "\n";
    EXPECT_GE(f1, 0.98);
    EXPECT_GE(pixel_f1, 0.98);
    EXPECT_LE(unlabelled_fraction, 0.05);
  }
}

TEST(LabelScene, ShadowFreeAndAllShadowAreUnlabelledWithAReason) {
  for (bool all_shadow : {false, true})
    for (bool slic : {true, false}) {
      const Scene scene = MakeScene(160, 120, kFlat, {0, 0, 0, 0}, all_shadow, 5);
      const Pipeline r = Label(scene, slic);
      EXPECT_EQ(r.result.status, LabellingStatus::kNoEvidence) << r.result.message;
      EXPECT_EQ(r.result.unary_decided, 0);
      EXPECT_EQ(r.result.unlabelled, r.seg.count);
      EXPECT_NE(r.result.message.find("shadow-free or entirely in shadow"), std::string::npos);
      for (float v : r.result.pixel_labels.values()) EXPECT_EQ(v, 0.5f);
      EXPECT_TRUE(std::isfinite(r.result.energy));
    }
}

TEST(LabelScene, DegenerateInputsDoNotCrash) {
  // No segment at all.
  Segmentation empty;
  empty.labels.Resize(8, 8, 1, -1);
  const ShadowLabelling none = LabelShadows(empty, {}, AggregateSamples(empty, {}, {}, {}));
  EXPECT_EQ(none.status, LabellingStatus::kNoEvidence);
  EXPECT_TRUE(none.labels.empty());
  // One segment with samples; several without any sample.
  const Scene scene = MakeScene(64, 48, kFlat, {0, 0, 32, 48}, false, 2);
  const Segmentation seg = SlicSegment(scene.image, Mask());
  const std::vector<SegmentStats> stats = ComputeSegmentStats(seg, scene.image);
  const ShadowLabelling no_samples = LabelShadows(seg, stats, AggregateSamples(seg, {}, {}, {}));
  EXPECT_EQ(no_samples.status, LabellingStatus::kNoEvidence);
  EXPECT_EQ(no_samples.unknown, seg.count);
  const ShadowLabelling one = LabelShadows(seg, stats, AggregateSamples(seg, {{16, 24}}, {scene.r0[0]}, {scene.r1[0]}));
  EXPECT_EQ(one.status, LabellingStatus::kNoEvidence);
}

TEST(LabelScene, SegmentsWithoutSamplesFollowTheirNeighbours) {
  const Scene scene = MakeScene(320, 240, kFlat, {60, 80, 260, 200}, false, 3);
  const Pipeline full = Label(scene, true);
  const std::vector<int> truth = TruthPerSegment(full.seg, scene.shadow);
  // Drop the samples of every 4th segment whose neighbours all share its true label.
  std::vector<int> dropped;
  for (int s = 0; s < full.seg.count; s += 4) {
    bool interior = true;
    for (int t : full.stats[s].neighbours) interior = interior && truth[t] == truth[s];
    if (interior) dropped.push_back(s);
  }
  const Pipeline r = Label(scene, true, dropped);  // same image → same segmentation
  ASSERT_EQ(r.seg.count, full.seg.count);
  int shadow_dropped = 0, wrong = 0;
  for (int s : dropped) {
    EXPECT_EQ(r.refl.known[s], 0);
    shadow_dropped += truth[s];
    wrong += r.result.labels[s] != (truth[s] ? 0 : 1);
  }
  std::cout << dropped.size() << " segments without samples (" << shadow_dropped << " in shadow): " << wrong
            << " not following their neighbours; " << r.result.message << "\n";
  EXPECT_GT(shadow_dropped, 5);
  EXPECT_EQ(wrong, 0);
  EXPECT_GE(ShadowF1(r.result.labels, truth), 0.98);
}

// Reported, never asserted (DESIGN.md): the graph is O(n²) in the segments with samples.
// Fraction of each segment's pixels inside a (wrong) proxy shadow rectangle.
std::vector<float> ProxyShadow(const Segmentation& seg, const Eigen::Vector4i& rect) {
  std::vector<float> inside(seg.count, 0.0f);
  std::vector<int> total(seg.count, 0);
  for (int y = 0; y < seg.labels.height(); ++y)
    for (int x = 0; x < seg.labels.width(); ++x) {
      const int s = seg.labels.at(x, y);
      if (s < 0) continue;
      ++total[s];
      inside[s] += x >= rect[0] && x < rect[2] && y >= rect[1] && y < rect[3];
    }
  for (int s = 0; s < seg.count; ++s) inside[s] = total[s] ? inside[s] / total[s] : 0.0f;
  return inside;
}

TEST(LabelPrior, ImageEvidenceCorrectsAShiftedProxyShadow) {
  const Scene scene = MakeScene(320, 240, kStripes, {60, 80, 260, 200}, false, 3, {0.02f, 0, 0, 0});
  const Pipeline r = Label(scene, true);
  // The proxy's shadow is 30 px too far right and 20 px too low (a displaced caster).
  const std::vector<float> proxy = ProxyShadow(r.seg, {90, 100, 290, 220});
  std::vector<int8_t> proxy_labels(r.seg.count);
  for (int s = 0; s < r.seg.count; ++s) proxy_labels[s] = proxy[s] >= 0.5f ? 0 : 1;
  const std::vector<int> truth = TruthPerSegment(r.seg, scene.shadow);
  const double proxy_f1 = ShadowF1(proxy_labels, truth);
  const ShadowLabelling result = LabelShadowsWithPrior(r.seg, r.stats, r.refl, proxy);
  const double f1 = ShadowF1(result.labels, truth);
  std::cout << "proxy F1 " << proxy_f1 << ", labels F1 " << f1 << "; " << result.message << "\n";
  EXPECT_LT(proxy_f1, 0.8);
  EXPECT_GE(f1, 0.98);
}

TEST(LabelPrior, WithoutImageEvidenceTheProxyDecides) {
  // Shadow-free photo: the image says nothing (H₀ ≈ H₁), the proxy says "lit": every segment lit.
  // With a proxy that wrongly claims a shadow, the reference evidence (lit twins all around) wins.
  const Scene scene = MakeScene(320, 240, kStripes, {0, 0, 0, 0}, false, 5);
  const Pipeline r = Label(scene, true);
  const ShadowLabelling lit = LabelShadowsWithPrior(r.seg, r.stats, r.refl, std::vector<float>(r.seg.count, 0.0f));
  for (int8_t l : lit.labels) EXPECT_EQ(l, 1);
  const ShadowLabelling wrong = LabelShadowsWithPrior(r.seg, r.stats, r.refl, ProxyShadow(r.seg, {100, 100, 140, 140}));
  int shadow = 0;
  for (int8_t l : wrong.labels) shadow += l == 0;
  EXPECT_EQ(shadow, 0) << wrong.message;
  for (float v : wrong.pixel_labels.values()) EXPECT_TRUE(v == 0.0f || v == 1.0f);
  EXPECT_THROW(LabelShadowsWithPrior(r.seg, r.stats, r.refl, {0.5f}), Error);
  EXPECT_THROW(LabelShadowsWithPrior(r.seg, r.stats, r.refl, std::vector<float>(r.seg.count, 2.0f)), Error);
}

TEST(LabelTiming, SlicSegmentsOfAMegapixelView) {
  const Scene scene = MakeScene(1024, 768, kStripes, {200, 250, 800, 600}, false, 12);
  const Segmentation seg = SlicSegment(scene.image, Mask());
  const std::vector<SegmentStats> stats = ComputeSegmentStats(seg, scene.image);
  const SegmentReflectances refl = AggregateSamples(seg, scene.samples, scene.r0, scene.r1);
  const auto t0 = std::chrono::steady_clock::now();
  const ShadowLabelling result = LabelShadows(seg, stats, refl);
  const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  const double f1 = ShadowF1(result.labels, TruthPerSegment(seg, scene.shadow));
  std::cout << "1024x768, " << seg.count << " SLIC segments: labelling " << ms << " ms, F1 " << f1 << "; "
            << result.message << "\n";
  RecordProperty("labelling_ms_1024x768", std::to_string(ms));
  EXPECT_GE(f1, 0.98);
}

}  // namespace
}  // namespace sunshift
