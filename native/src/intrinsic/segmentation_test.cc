#include "intrinsic/segmentation.h"

#include <gtest/gtest.h>
#include <tbb/global_control.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <ctime>
#include <iostream>
#include <limits>
#include <map>
#include <random>

#include "core/color.h"
#include "core/error.h"

namespace sunshift {
namespace {

struct Synthetic {
  Image image;   // linear RGB
  ImageI truth;  // region id per pixel
};

// Flat-colour rectangles (corners on an 8-px lattice, so no region is thinner than 8 px) over a
// background, plus Gaussian noise of sigma_srgb on the sRGB-encoded values. Up to 20 regions get
// distinct colours at least 20 Lab units apart; beyond that (timing images only) colours repeat.
Synthetic Rectangles(int w, int h, int rectangles, float sigma_srgb, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> unit(0.05f, 0.95f);
  std::vector<Eigen::Vector3f> palette;  // sRGB-encoded
  std::vector<Eigen::Vector3f> palette_lab;
  while (static_cast<int>(palette.size()) < std::min(rectangles + 1, 20)) {
    const Eigen::Vector3f c(unit(rng), unit(rng), unit(rng));
    const Eigen::Vector3f lab = LinearRgbToLab(SrgbToLinear(c[0]), SrgbToLinear(c[1]), SrgbToLinear(c[2]));
    bool far = true;
    for (const auto& other : palette_lab) far = far && (other - lab).norm() >= 20.0f;
    if (!far) continue;
    palette.push_back(c);
    palette_lab.push_back(lab);
  }
  Synthetic out;
  out.truth.Resize(w, h, 1, 0);
  std::uniform_int_distribution<int> gx(0, w / 8 - 1), gy(0, h / 8 - 1), size(2, 8);
  for (int r = 1; r <= rectangles; ++r) {
    const int x0 = gx(rng) * 8, y0 = gy(rng) * 8;
    const int x1 = std::min(w, x0 + size(rng) * 8), y1 = std::min(h, y0 + size(rng) * 8);
    for (int y = y0; y < y1; ++y)
      for (int x = x0; x < x1; ++x) out.truth.at(x, y) = r;
  }
  std::normal_distribution<float> noise(0.0f, sigma_srgb);
  out.image.Resize(w, h, 3);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      for (int c = 0; c < 3; ++c)
        out.image.at(x, y, c) =
            SrgbToLinear(std::clamp(palette[out.truth.at(x, y) % palette.size()][c] + noise(rng), 0.0f, 1.0f));
  return out;
}

bool IsBoundary(const ImageI& labels, int x, int y) {
  const int v = labels.at(x, y);
  return (x > 0 && labels.at(x - 1, y) != v) || (x + 1 < labels.width() && labels.at(x + 1, y) != v) ||
         (y > 0 && labels.at(x, y - 1) != v) || (y + 1 < labels.height() && labels.at(x, y + 1) != v);
}

// Fraction of true edge pixels with a segment boundary pixel within 1 px (Chebyshev).
double BoundaryRecall(const ImageI& segments, const ImageI& truth) {
  int edges = 0, recalled = 0;
  for (int y = 0; y < truth.height(); ++y)
    for (int x = 0; x < truth.width(); ++x) {
      if (!IsBoundary(truth, x, y)) continue;
      ++edges;
      bool found = false;
      for (int qy = std::max(0, y - 1); qy <= std::min(truth.height() - 1, y + 1) && !found; ++qy)
        for (int qx = std::max(0, x - 1); qx <= std::min(truth.width() - 1, x + 1) && !found; ++qx)
          found = IsBoundary(segments, qx, qy);
      recalled += found;
    }
  return edges ? static_cast<double>(recalled) / edges : 1.0;
}

// Undersegmentation error of Neubert & Protzel: (1/N) Σ_s Σ_g min(|s ∩ g|, |s \ g|) over valid pixels.
double UndersegmentationError(const ImageI& segments, const ImageI& truth) {
  std::map<std::pair<int, int>, int> overlap;
  std::map<int, int> size;
  int n = 0;
  for (size_t i = 0; i < segments.pixel_count(); ++i) {
    const int s = segments.data()[i];
    if (s < 0) continue;
    ++overlap[{s, truth.data()[i]}];
    ++size[s];
    ++n;
  }
  double error = 0;
  for (const auto& [key, count] : overlap) error += std::min(count, size[key.first] - count);
  return n ? error / n : 0.0;
}

// Every segment id in [0, count) occurs and forms one 4-connected piece.
void ExpectConnectedAndCompact(const Segmentation& seg) {
  const ImageI& l = seg.labels;
  std::vector<int> seen(seg.count, 0);
  std::vector<uint8_t> visited(l.pixel_count(), 0);
  for (int y = 0; y < l.height(); ++y)
    for (int x = 0; x < l.width(); ++x) {
      const int s = l.at(x, y);
      if (s < 0 || visited[static_cast<size_t>(y) * l.width() + x]) continue;
      ASSERT_LT(s, seg.count);
      ++seen[s];
      std::vector<std::pair<int, int>> stack{{x, y}};
      visited[static_cast<size_t>(y) * l.width() + x] = 1;
      while (!stack.empty()) {
        const auto [px, py] = stack.back();
        stack.pop_back();
        const int nx[4] = {px - 1, px + 1, px, px}, ny[4] = {py, py, py - 1, py + 1};
        for (int k = 0; k < 4; ++k) {
          if (nx[k] < 0 || ny[k] < 0 || nx[k] >= l.width() || ny[k] >= l.height()) continue;
          const size_t q = static_cast<size_t>(ny[k]) * l.width() + nx[k];
          if (visited[q] || l.at(nx[k], ny[k]) != s) continue;
          visited[q] = 1;
          stack.emplace_back(nx[k], ny[k]);
        }
      }
    }
  for (int s = 0; s < seg.count; ++s) EXPECT_EQ(seen[s], 1) << "segment " << s;
}

TEST(SegLab, KnownValues) {
  const Eigen::Vector3f white = LinearRgbToLab(1, 1, 1);
  EXPECT_NEAR(white[0], 100.0f, 0.01f);
  EXPECT_NEAR(white[1], 0.0f, 0.01f);
  EXPECT_NEAR(white[2], 0.0f, 0.01f);
  const Eigen::Vector3f red = LinearRgbToLab(1, 0, 0);  // sRGB #FF0000
  EXPECT_NEAR(red[0], 53.24f, 0.05f);
  EXPECT_NEAR(red[1], 80.09f, 0.05f);
  EXPECT_NEAR(red[2], 67.20f, 0.05f);
  const float grey = SrgbToLinear(0.5f);  // sRGB #808080-ish: L* = 53.39
  EXPECT_NEAR(LinearRgbToLab(grey, grey, grey)[0], 53.39f, 0.05f);
  EXPECT_NEAR(LinearRgbToLab(0, 0, 0)[0], 0.0f, 1e-4f);
  // white_level scales the input: 2.0 with white 2.0 is white.
  EXPECT_NEAR(LinearRgbToLab(2, 2, 2, 2.0f)[0], 100.0f, 0.01f);
}

struct Scores {
  double recall, undersegmentation;
  int count;
};

Scores Score(const Segmentation& seg, const ImageI& truth) {
  return {BoundaryRecall(seg.labels, truth), UndersegmentationError(seg.labels, truth), seg.count};
}

// Moderate (≈ 2 Lab units) and heavy (≈ 5–8, near h_r) noise.
TEST(SegMeanShift, FollowsColourEdges) {
  for (float sigma : {0.02f, 0.05f}) {
    const Synthetic scene = Rectangles(200, 152, 14, sigma, 7);
    const Segmentation seg = MeanShiftSegment(scene.image, Mask());
    const Scores s = Score(seg, scene.truth);
    std::cout << "mean-shift, noise " << sigma << ": " << s.count << " segments, boundary recall " << s.recall
              << ", UE " << s.undersegmentation << "\n";
    EXPECT_GE(s.recall, 0.95);
    EXPECT_LE(s.undersegmentation, 0.01);
    ExpectConnectedAndCompact(seg);
  }
}

TEST(SegSlic, FollowsColourEdges) {
  for (float sigma : {0.02f, 0.05f}) {
    const Synthetic scene = Rectangles(200, 152, 14, sigma, 7);
    const Segmentation seg = SlicSegment(scene.image, Mask());
    const Scores s = Score(seg, scene.truth);
    std::cout << "SLIC, noise " << sigma << ": " << s.count << " segments, boundary recall " << s.recall << ", UE "
              << s.undersegmentation << "\n";
    EXPECT_GE(s.recall, 0.95);
    EXPECT_LE(s.undersegmentation, 0.01);
    // Roughly one segment per S×S cell (connectivity pieces and merges move it a little).
    EXPECT_GT(seg.count, 200 * 152 / (12 * 12) * 0.7);
    EXPECT_LT(seg.count, 200 * 152 / (12 * 12) * 1.6);
    ExpectConnectedAndCompact(seg);
  }
}

// Mean-shift joins neighbours with close modes, transitively; a soft shadow edge (a ramp from a
// shadowed to a lit colour) must still not chain the two flat sides into one segment.
TEST(SegMeanShift, DoesNotChainAcrossAPenumbraRamp) {
  for (int ramp : {4, 8, 16, 32}) {
    const int w = 200, h = 60;
    Image image(w, h, 3);
    std::mt19937 rng(1);
    std::normal_distribution<float> noise(0.0f, 0.01f);
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) {
        const float t = std::clamp((x - 100.0f + ramp / 2.0f) / ramp, 0.0f, 1.0f);  // 0 shadow … 1 lit
        const float v = 0.08f + t * 0.32f;
        for (int c = 0; c < 3; ++c) image.at(x, y, c) = v * (c == 2 ? 1.2f - 0.2f * t : 1.0f) * (1 + noise(rng));
      }
    const Segmentation seg = MeanShiftSegment(image, Mask());
    EXPECT_NE(seg.labels.at(10, 30), seg.labels.at(190, 30)) << "ramp " << ramp;
    // No segment holds pixels of both flat sides.
    std::vector<int> left(seg.count, 0), right(seg.count, 0);
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) {
        if (x < 100 - ramp / 2) ++left[seg.labels.at(x, y)];
        if (x >= 100 + ramp / 2) ++right[seg.labels.at(x, y)];
      }
    for (int s = 0; s < seg.count; ++s) EXPECT_FALSE(left[s] > 0 && right[s] > 0) << "ramp " << ramp;
  }
}

TEST(SegMeanShift, MergesRegionsBelowTheMinimumSize) {
  const Synthetic scene = Rectangles(160, 120, 10, 0.05f, 3);  // heavy noise: many tiny modes
  const Segmentation seg = MeanShiftSegment(scene.image, Mask());
  std::vector<int> size(seg.count, 0);
  for (int v : seg.labels.values()) ++size[v];
  EXPECT_GE(*std::min_element(size.begin(), size.end()), MeanShiftOptions().min_region_px);
}

// Masked and non-finite pixels are -1; every other pixel has a segment.
template <typename Segmenter>
void CheckExclusion(Segmenter segment) {
  Synthetic scene = Rectangles(120, 96, 8, 0.02f, 11);
  Mask mask(120, 96, 1, 1);
  std::mt19937 rng(5);
  std::uniform_int_distribution<int> px(0, 119), py(0, 95);
  for (int y = 30; y < 60; ++y)
    for (int x = 40; x < 90; ++x) mask.at(x, y) = 0;
  for (int i = 0; i < 200; ++i) mask.at(px(rng), py(rng)) = 0;
  scene.image.at(5, 5, 1) = std::numeric_limits<float>::quiet_NaN();
  scene.image.at(6, 5, 0) = std::numeric_limits<float>::infinity();
  const Segmentation seg = segment(scene.image, mask);
  for (int y = 0; y < 96; ++y)
    for (int x = 0; x < 120; ++x) {
      const bool excluded = mask.at(x, y) == 0 || (y == 5 && (x == 5 || x == 6));
      if (excluded)
        EXPECT_EQ(seg.labels.at(x, y), -1) << x << "," << y;
      else
        EXPECT_GE(seg.labels.at(x, y), 0) << x << "," << y;
    }
  ExpectConnectedAndCompact(seg);
}

TEST(SegMeanShift, MaskedPixelsAreExcluded) {
  CheckExclusion([](const Image& im, const Mask& m) { return MeanShiftSegment(im, m); });
}

TEST(SegSlic, MaskedPixelsAreExcluded) {
  CheckExclusion([](const Image& im, const Mask& m) { return SlicSegment(im, m); });
}

TEST(SegMeanShift, AllMaskedGivesNoSegment) {
  const Synthetic scene = Rectangles(40, 32, 2, 0.02f, 1);
  const Mask none(40, 32, 1, 0);
  EXPECT_EQ(MeanShiftSegment(scene.image, none).count, 0);
  EXPECT_EQ(SlicSegment(scene.image, none).count, 0);
}

// Same input → same labels, whatever the number of threads.
TEST(SegDeterminism, SameLabelsOnOneAndTwoThreads) {
  const Synthetic scene = Rectangles(256, 200, 16, 0.03f, 21);
  Segmentation ms1, slic1;
  {
    tbb::global_control one(tbb::global_control::max_allowed_parallelism, 1);
    ms1 = MeanShiftSegment(scene.image, Mask());
    slic1 = SlicSegment(scene.image, Mask());
  }
  const Segmentation ms2 = MeanShiftSegment(scene.image, Mask());
  const Segmentation slic2 = SlicSegment(scene.image, Mask());
  EXPECT_EQ(ms1.count, ms2.count);
  EXPECT_TRUE(ms1.labels.values() == ms2.labels.values());
  EXPECT_EQ(slic1.count, slic2.count);
  EXPECT_TRUE(slic1.labels.values() == slic2.labels.values());
  EXPECT_TRUE(MeanShiftSegment(scene.image, Mask()).labels.values() == ms2.labels.values());
}

// The basin-of-attraction speed-up changes little against every pixel climbing alone.
TEST(SegMeanShift, SpeedUpAgreesWithExactClimb) {
  const Synthetic scene = Rectangles(120, 96, 8, 0.02f, 4);
  MeanShiftOptions exact;
  exact.basin_radius = 0;
  const Scores fast = Score(MeanShiftSegment(scene.image, Mask()), scene.truth);
  const Scores slow = Score(MeanShiftSegment(scene.image, Mask(), exact), scene.truth);
  EXPECT_GE(slow.recall, 0.95);
  EXPECT_LE(slow.undersegmentation, 0.01);
  EXPECT_NEAR(fast.recall, slow.recall, 0.03);
}

TEST(SegErrors, BadInputsThrow) {
  const Image two_channels(10, 10, 2);
  EXPECT_THROW(MeanShiftSegment(two_channels, Mask()), Error);
  EXPECT_THROW(SlicSegment(two_channels, Mask()), Error);
  const Image rgb(10, 10, 3, 0.5f);
  EXPECT_THROW(MeanShiftSegment(rgb, Mask(9, 10, 1, 1)), Error);
  EXPECT_THROW(SlicSegment(rgb, Mask(10, 10, 3, 1)), Error);
  MeanShiftOptions bad;
  bad.range_bandwidth_lab = 0;
  EXPECT_THROW(MeanShiftSegment(rgb, Mask(), bad), Error);
  SlicOptions bad_slic;
  bad_slic.region_size_px = 1;
  EXPECT_THROW(SlicSegment(rgb, Mask(), bad_slic), Error);
}

TEST(SegStats, TwoHalves) {
  // Left half grey 0.2 (linear), right half 0.6; hand-made segmentation along the colour edge,
  // plus one excluded column.
  const int w = 20, h = 10;
  Image image(w, h, 3);
  Segmentation seg;
  seg.labels.Resize(w, h, 1, -1);
  seg.count = 2;
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const float v = x < 10 ? 0.2f : 0.6f;
      for (int c = 0; c < 3; ++c) image.at(x, y, c) = v;
      if (x != 19) seg.labels.at(x, y) = x < 10 ? 0 : 1;
    }
  const std::vector<SegmentStats> stats = ComputeSegmentStats(seg, image);
  ASSERT_EQ(stats.size(), 2u);
  EXPECT_EQ(stats[0].pixel_count, 100);
  EXPECT_EQ(stats[1].pixel_count, 90);
  EXPECT_NEAR(stats[0].centroid_px.x(), 4.5f, 1e-5f);
  EXPECT_NEAR(stats[0].centroid_px.y(), 4.5f, 1e-5f);
  EXPECT_NEAR(stats[1].centroid_px.x(), 14.0f, 1e-5f);
  EXPECT_EQ(stats[0].neighbours, std::vector<int>{1});
  EXPECT_EQ(stats[1].neighbours, std::vector<int>{0});
  EXPECT_NEAR(stats[0].mean_lab[0], LinearRgbToLab(0.2f, 0.2f, 0.2f)[0], 1e-3f);
  const int bins = SegmentStatsOptions().histogram_bins;
  ASSERT_EQ(stats[0].histogram.size(), 3u * bins);
  for (const SegmentStats& s : stats)
    for (int c = 0; c < 3; ++c) {
      float total = 0;
      for (int j = 0; j < bins; ++j) total += s.histogram[c * bins + j];
      EXPECT_NEAR(total, 1.0f, 1e-5f);
    }
  // Grey has a = b = 0, the centre of the a and b ranges: the two middle bins share it equally.
  EXPECT_NEAR(stats[0].histogram[bins + bins / 2 - 1], 0.5f, 1e-3f);
  EXPECT_NEAR(stats[0].histogram[bins + bins / 2], 0.5f, 1e-3f);
  EXPECT_NEAR(ChiSquaredDistance(stats[0].histogram, stats[0].histogram), 0.0, 1e-12);
  // L* 51.8 vs 81.8: disjoint L marginals (distance 1 of 3), identical a and b marginals.
  EXPECT_NEAR(ChiSquaredDistance(stats[0].histogram, stats[1].histogram), 1.0 / 3.0, 1e-6);
  EXPECT_THROW(ChiSquaredDistance(stats[0].histogram, std::vector<float>(3)), Error);
  EXPECT_THROW(ComputeSegmentStats(seg, Image(19, 10, 3)), Error);
}

TEST(SegStats, AdjacencyIsSymmetricAndMatchesPixels) {
  const Synthetic scene = Rectangles(160, 120, 12, 0.02f, 9);
  const Segmentation seg = SlicSegment(scene.image, Mask());
  const std::vector<SegmentStats> stats = ComputeSegmentStats(seg, scene.image);
  int total = 0;
  for (int s = 0; s < seg.count; ++s) {
    total += stats[s].pixel_count;
    for (int t : stats[s].neighbours) {
      EXPECT_NE(t, s);
      EXPECT_TRUE(std::binary_search(stats[t].neighbours.begin(), stats[t].neighbours.end(), s));
    }
  }
  EXPECT_EQ(total, 160 * 120);
  // Recount adjacency straight from the pixels.
  std::vector<std::vector<int>> expected(seg.count);
  for (int y = 0; y < 120; ++y)
    for (int x = 0; x < 160; ++x) {
      const int a = seg.labels.at(x, y);
      if (x + 1 < 160 && seg.labels.at(x + 1, y) != a) {
        expected[a].push_back(seg.labels.at(x + 1, y));
        expected[seg.labels.at(x + 1, y)].push_back(a);
      }
      if (y + 1 < 120 && seg.labels.at(x, y + 1) != a) {
        expected[a].push_back(seg.labels.at(x, y + 1));
        expected[seg.labels.at(x, y + 1)].push_back(a);
      }
    }
  for (int s = 0; s < seg.count; ++s) {
    std::sort(expected[s].begin(), expected[s].end());
    expected[s].erase(std::unique(expected[s].begin(), expected[s].end()), expected[s].end());
    EXPECT_EQ(stats[s].neighbours, expected[s]);
  }
}

// Timings are reported, never asserted (DESIGN.md: speed is measured by bench/).
TEST(SegTiming, MeanShiftAndSlic) {
  for (const auto& [w, h] : {std::pair<int, int>{320, 240}, std::pair<int, int>{1024, 768}}) {
    Synthetic scene = Rectangles(w, h, w / 10, 0.02f, 17);
    // A smooth illumination ramp and a ±15 % texture, so that the image is not piecewise flat.
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) {
        const float texture = 1.0f + 0.15f * std::sin(x / 7.0f) * std::sin(y / 5.0f);
        for (int c = 0; c < 3; ++c) scene.image.at(x, y, c) *= (0.6f + 0.4f * x / w) * texture;
      }
    // Best of 3 wall times, and the process CPU time of that run (the machine may be shared).
    struct Timing {
      double wall_ms = std::numeric_limits<double>::infinity(), cpu_ms = 0;
      int count = 0;
    };
    const auto time = [&](auto&& f) {
      Timing best;
      for (int run = 0; run < 3; ++run) {
        const std::clock_t c0 = std::clock();
        const auto t0 = std::chrono::steady_clock::now();
        const int count = f().count;
        const double wall = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
        const double cpu = 1000.0 * (std::clock() - c0) / CLOCKS_PER_SEC;
        if (wall < best.wall_ms) best = {wall, cpu, count};
      }
      return best;
    };
    const Timing ms = time([&] { return MeanShiftSegment(scene.image, Mask()); });
    const Timing slic = time([&] { return SlicSegment(scene.image, Mask()); });
    std::cout << w << "x" << h << ": mean-shift " << ms.wall_ms << " ms wall, " << ms.cpu_ms << " ms CPU (" << ms.count
              << " segments); SLIC " << slic.wall_ms << " ms wall, " << slic.cpu_ms << " ms CPU (" << slic.count
              << " segments)\n";
    RecordProperty(Format("meanshift_ms_", w, "x", h), std::to_string(ms.wall_ms));
    RecordProperty(Format("slic_ms_", w, "x", h), std::to_string(slic.wall_ms));
    const int ms_count = ms.count, slic_count = slic.count;
    EXPECT_GT(ms_count, 0);
    EXPECT_GT(slic_count, 0);
  }
}

}  // namespace
}  // namespace sunshift
