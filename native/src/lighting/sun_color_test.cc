#include "lighting/sun_color.h"

#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "core/error.h"

namespace sunshift {
namespace {

// A synthetic view of flat ground facing the camera and the sun: every pixel at depth 5 m with
// normal +Z and sun cosine `cosine`; the proxy says the pixels with x >= shadow_from_x are in
// shadow (ṽ = 0). The photo is I = R · (v · L_sun · c + E) exactly (eq. 3.1), with the reflectance
// constant along each row (so a horizontal walk across the boundary stays on one material) and
// different per row; the photographed shadow has visibility photo_shadow_visibility (1: none).
struct SyntheticView {
  Image radiance;
  Mask valid;
  ViewMaps maps;
  PixelLighting lighting;
  SunColorView Input() const { return {&radiance, &valid, &maps, &lighting}; }
};

SyntheticView MakeView(const Eigen::Vector3d& sun_color, const Eigen::Vector3d& env_shading, double cosine,
                       int shadow_from_x, double photo_shadow_visibility = 0.0, int width = 64, int height = 48) {
  SyntheticView v;
  v.radiance.Resize(width, height, 3);
  v.valid.Resize(width, height, 1, 1);
  v.maps.depth_m.Resize(width, height, 1, 5.0f);
  v.maps.normal_world.Resize(width, height, 3);
  v.maps.triangle_id.Resize(width, height, 1, 0);
  v.maps.barycentric.Resize(width, height, 3);
  PixelLighting& l = v.lighting;
  l.covered.Resize(width, height, 1, 1);
  l.normal_world.Resize(width, height, 3);
  l.position_world.Resize(width, height, 3);
  l.sun_cosine.Resize(width, height, 1, static_cast<float>(cosine));
  l.visibility.Resize(width, height, 1);
  l.sky_shading.Resize(width, height, 3);
  l.indirect_shading.Resize(width, height, 3);
  for (int y = 0; y < height; ++y) {
    // Four materials in bands of rows: a grey, a red brick, a green, a blue-grey.
    const Eigen::Vector3d materials[4] = {{0.5, 0.5, 0.5}, {0.6, 0.3, 0.2}, {0.25, 0.45, 0.2}, {0.3, 0.35, 0.5}};
    const Eigen::Vector3d reflectance = materials[(y / 6) % 4];
    for (int x = 0; x < width; ++x) {
      v.maps.normal_world.at(x, y, 2) = 1.0f;
      l.normal_world.at(x, y, 2) = 1.0f;
      l.position_world.at(x, y, 0) = static_cast<float>(x);
      l.position_world.at(x, y, 1) = static_cast<float>(y);
      const bool proxy_shadow = x >= shadow_from_x;
      l.visibility.at(x, y) = proxy_shadow ? 0.0f : 1.0f;
      const double photo_visibility = proxy_shadow ? photo_shadow_visibility : 1.0;
      for (int c = 0; c < 3; ++c) {
        // S_env split 40/60 into sky and indirect: eq. 3.5 only sees their sum.
        l.sky_shading.at(x, y, c) = static_cast<float>(0.4 * env_shading[c]);
        l.indirect_shading.at(x, y, c) = static_cast<float>(0.6 * env_shading[c]);
        v.radiance.at(x, y, c) =
            static_cast<float>(reflectance[c] * (photo_visibility * sun_color[c] * cosine + env_shading[c]));
      }
    }
  }
  return v;
}

const Eigen::Vector3d kSun(1.43, 1.36, 1.26);  // the courtyard's GT L_sun
const Eigen::Vector3d kEnv(0.22, 0.28, 0.40);  // a bluish sky + indirect shading

TEST(SunColor, Eq35RecoversAKnownSunFromSyntheticPairs) {
  const SyntheticView view = MakeView(kSun, kEnv, 0.8, 32);
  const SunColorEstimate e = EstimateSunColor({view.Input()});
  ASSERT_TRUE(e.ok) << e.message;
  EXPECT_GE(e.pairs, 10u);
  ASSERT_EQ(e.pairs_per_view.size(), 1u);
  EXPECT_EQ(e.pairs_per_view[0], e.pairs);
  // Every pair is exact up to float rounding of the synthetic image: relative 1e-5.
  for (int c = 0; c < 3; ++c) EXPECT_NEAR(e.color[c], kSun[c], 1e-5 * kSun[c]) << "channel " << c;
  EXPECT_LT(e.spread.maxCoeff(), 1e-5);
}

TEST(SunColor, Eq35UsesTheSunCosineAndTheEnvShading) {
  // A grazing sun and a darker, redder environment: the same L_sun must come back.
  const Eigen::Vector3d sun(0.9, 0.7, 0.45), env(0.30, 0.20, 0.12);
  const SyntheticView view = MakeView(sun, env, 0.35, 20);
  const SunColorEstimate e = EstimateSunColor({view.Input()});
  ASSERT_TRUE(e.ok) << e.message;
  for (int c = 0; c < 3; ++c) EXPECT_NEAR(e.color[c], sun[c], 1e-5 * sun[c]) << "channel " << c;
}

TEST(SunColor, RejectsPairsWithoutAPhotographedShadow) {
  // The proxy claims a shadow the photo does not have: I_l = I_s, so eq. 3.5 gives L = 0 (or
  // noise around it) for every pair. None may be accepted, and the result is finite.
  const SyntheticView view = MakeView(kSun, kEnv, 0.8, 32, /*photo_shadow_visibility=*/1.0);
  const SunColorEstimate e = EstimateSunColor({view.Input()});
  EXPECT_EQ(e.pairs, 0u);
  EXPECT_FALSE(e.ok);
  EXPECT_TRUE(e.color.allFinite());
  EXPECT_EQ(e.color, Eigen::Vector3d::Zero());
  EXPECT_NE(e.message.find("no lit/shadow pairs"), std::string::npos) << e.message;
}

TEST(SunColor, RejectsPairsWhoseLitSideIsBarelyBrighter) {
  // A faint photographed shadow (v = 0.97 where the proxy says 0): I_l ≈ I_s, and eq. 3.5 would
  // return a small positive L ≈ 0.03 · L_sun · E / (0.97 · L_sun · c + E) per pair, a gross
  // underestimate. Such pairs carry no usable contrast (SunColorOptions::min_relative_contrast).
  const SyntheticView view = MakeView(kSun, kEnv, 0.8, 32, /*photo_shadow_visibility=*/0.97);
  const SunColorEstimate e = EstimateSunColor({view.Input()});
  EXPECT_EQ(e.pairs, 0u) << e.color.transpose();
  // The same scene with the check off accepts them, which is what the check is for.
  SunColorOptions off;
  off.min_relative_contrast = 0.0;
  const SunColorEstimate unchecked = EstimateSunColor({view.Input()}, off);
  ASSERT_GT(unchecked.pairs, 0u);
  EXPECT_LT(unchecked.color.maxCoeff(), 0.2 * kSun.minCoeff());
}

TEST(SunColor, RejectsPairsWithZeroShading) {
  // No sky and no indirect light: the shadow is black (I_s = 0), the denominator of eq. 3.5
  // I_s · c_l vanishes, so every pair must be rejected instead of returning Inf or NaN.
  const SyntheticView view = MakeView(kSun, Eigen::Vector3d::Zero(), 0.8, 32);
  const SunColorEstimate e = EstimateSunColor({view.Input()});
  EXPECT_EQ(e.pairs, 0u);
  EXPECT_FALSE(e.ok);
  EXPECT_TRUE(e.color.allFinite());
  EXPECT_TRUE(e.spread.allFinite());
}

TEST(SunColor, ViewsWithoutPairsReportZeroAndDoNotBiasTheOthers) {
  // One good view, one all-lit view (no shadow: no boundary), one all-shadow view (no lit side).
  const SyntheticView good = MakeView(kSun, kEnv, 0.8, 32);
  const SyntheticView all_lit = MakeView(kSun, kEnv, 0.8, /*shadow_from_x=*/1000);
  const SyntheticView all_shadow = MakeView(kSun, kEnv, 0.8, /*shadow_from_x=*/0);
  const SunColorEstimate e = EstimateSunColor({good.Input(), all_lit.Input(), all_shadow.Input()});
  ASSERT_TRUE(e.ok) << e.message;
  ASSERT_EQ(e.pairs_per_view.size(), 3u);
  EXPECT_GT(e.pairs_per_view[0], 0u);
  EXPECT_EQ(e.pairs_per_view[1], 0u);
  EXPECT_EQ(e.pairs_per_view[2], 0u);
  EXPECT_EQ(e.confident_shadow_pixels[1], 0u);
  for (int c = 0; c < 3; ++c) EXPECT_NEAR(e.color[c], kSun[c], 1e-5 * kSun[c]);
}

TEST(SunColor, NoPairsInAnyViewIsAClearReportNotNaN) {
  // The documented fallback: pairs = 0, ok = false, colour 0 and a message; decompose then stops
  // with an error that names the scene and asks for "color" in scene.json (pipeline/decompose.cc).
  const SyntheticView all_lit = MakeView(kSun, kEnv, 0.8, 1000);
  const SyntheticView all_shadow = MakeView(kSun, kEnv, 0.8, 0);
  const SunColorEstimate e = EstimateSunColor({all_lit.Input(), all_shadow.Input()});
  EXPECT_EQ(e.pairs, 0u);
  EXPECT_FALSE(e.ok);
  EXPECT_EQ(e.color, Eigen::Vector3d::Zero());
  EXPECT_TRUE(e.spread.allFinite());
  EXPECT_FALSE(e.message.empty());
}

TEST(SunColor, FewPairsAreKeptButFlaggedUnreliable) {
  // A 4-row strip gives a handful of boundary samples, fewer than min_pairs = 10: the median is
  // still returned (and correct here) with ok = false and a message saying so.
  const SyntheticView view = MakeView(kSun, kEnv, 0.8, 32, 0.0, 64, 8);
  const SunColorEstimate e = EstimateSunColor({view.Input()});
  ASSERT_GT(e.pairs, 0u);
  ASSERT_LT(e.pairs, 10u);
  EXPECT_FALSE(e.ok);
  EXPECT_NE(e.message.find("uncertain"), std::string::npos) << e.message;
  for (int c = 0; c < 3; ++c) EXPECT_NEAR(e.color[c], kSun[c], 1e-5 * kSun[c]);
}

// Brute-force √(mean (value − centre of its label)²) for the labels and centres KMeans1D returned.
double RmsResidual(const std::vector<float>& values, const std::vector<int>& label, const std::vector<double>& centres) {
  double squares = 0.0;
  for (size_t i = 0; i < values.size(); ++i) squares += std::pow(values[i] - centres[static_cast<size_t>(label[i])], 2);
  return std::sqrt(squares / static_cast<double>(values.size()));
}

TEST(KMeans1D, SeparatedClustersConvergeToTheirMeansWithTheirResidual) {
  // Three groups of luminances around 0.1, 0.5 and 0.9 with spreads ±0.01, ±0.02, ±0.03.
  std::vector<float> values;
  for (int i = 0; i < 30; ++i) {
    const float u = static_cast<float>(i % 3 - 1);  // -1, 0, +1
    values.insert(values.end(), {0.1f + 0.01f * u, 0.5f + 0.02f * u, 0.9f + 0.03f * u});
  }
  std::vector<double> centres;
  KMeansReport report;
  const std::vector<int> label = KMeans1D(values, 3, 100, 1e-7, &centres, &report);
  EXPECT_TRUE(report.converged);
  EXPECT_GE(report.iterations, 1);
  EXPECT_LE(report.iterations, 100);
  EXPECT_LT(report.last_move, 1e-7);
  EXPECT_EQ(report.values, values.size());
  ASSERT_EQ(centres.size(), 3u);
  for (int k = 0; k < 3; ++k) EXPECT_NEAR(centres[k], 0.1 + 0.4 * k, 1e-6) << k;
  // The within-cluster rms: each group's spread is 0.01·k·√(2/3) for k = 1, 2, 3, equal counts.
  const double expected = std::sqrt((2.0 / 3.0) * (1e-4 + 4e-4 + 9e-4) / 3.0);
  EXPECT_NEAR(report.rms_residual, expected, 1e-6);
  EXPECT_NEAR(report.rms_residual, RmsResidual(values, label, centres), 1e-12);
}

TEST(KMeans1D, TheIterationCapStopsAnUnconvergedRunAndSaysSo) {
  // Skewed values (u³ on a grid): the quantile start is not the fixed point, Lloyd needs rounds.
  std::vector<float> values;
  for (int i = 0; i < 1000; ++i) values.push_back(static_cast<float>(std::pow(i / 1000.0, 3)));
  std::vector<double> free_centres, capped_centres;
  KMeansReport free, capped;
  const std::vector<int> free_label = KMeans1D(values, 4, 100, 1e-7, &free_centres, &free);
  ASSERT_TRUE(free.converged);
  ASSERT_GE(free.iterations, 3);  // a property of these values; the cap below must bite
  const std::vector<int> capped_label = KMeans1D(values, 4, 2, 1e-7, &capped_centres, &capped);
  EXPECT_FALSE(capped.converged);
  EXPECT_EQ(capped.iterations, 2);
  EXPECT_GE(capped.last_move, 1e-7);
  // Lloyd never increases the objective: the capped run's residual is at least the converged one's.
  EXPECT_GE(capped.rms_residual, free.rms_residual);
  EXPECT_NEAR(capped.rms_residual, RmsResidual(values, capped_label, capped_centres), 1e-12);
  EXPECT_NEAR(free.rms_residual, RmsResidual(values, free_label, free_centres), 1e-12);
  // A loose tolerance stops earlier than a tight one, converged.
  KMeansReport loose;
  KMeans1D(values, 4, 100, 1e-2, &capped_centres, &loose);
  EXPECT_TRUE(loose.converged);
  EXPECT_LT(loose.iterations, free.iterations);
}

TEST(KMeans1D, EmptyInputAndBadArguments) {
  std::vector<double> centres;
  KMeansReport report;
  report.rms_residual = -1.0;
  EXPECT_TRUE(KMeans1D({}, 4, 100, 1e-7, &centres, &report).empty());
  EXPECT_TRUE(report.converged);
  EXPECT_EQ(report.values, 0u);
  EXPECT_EQ(report.rms_residual, 0.0);  // no values, no residual: not NaN
  const std::vector<float> values = {0.1f, 0.2f};
  EXPECT_THROW(KMeans1D(values, 0, 100, 1e-7, &centres), Error);
  EXPECT_THROW(KMeans1D(values, 2, 0, 1e-7, &centres), Error);
  EXPECT_THROW(KMeans1D(values, 2, 100, 0.0, &centres), Error);
  EXPECT_THROW(KMeans1D(values, 2, 100, std::nan(""), &centres), Error);
}

TEST(SunColor, ReportsTheKMeansOfEveryView) {
  const SyntheticView good = MakeView(kSun, kEnv, 0.8, 32);
  const SyntheticView all_lit = MakeView(kSun, kEnv, 0.8, 1000);
  SunColorOptions capped;
  capped.kmeans_max_iterations = 1;
  const SunColorEstimate e = EstimateSunColor({good.Input(), all_lit.Input()});
  ASSERT_EQ(e.kmeans_per_view.size(), 2u);
  for (const KMeansReport& k : e.kmeans_per_view) {
    EXPECT_TRUE(k.converged);
    EXPECT_EQ(k.values, 64u * 48u);  // every pixel is covered and valid
  }
  EXPECT_GT(e.kmeans_per_view[0].rms_residual, 0.0);  // 4 materials lit and in shadow: 8 luminances, K = 4
  EXPECT_EQ(e.kmeans_per_view[1].rms_residual, 0.0);  // all lit: 4 luminances in equal numbers, one per centre
  const SunColorEstimate c = EstimateSunColor({good.Input(), all_lit.Input()}, capped);
  for (const KMeansReport& k : c.kmeans_per_view) EXPECT_EQ(k.iterations, 1);
}

}  // namespace
}  // namespace sunshift
