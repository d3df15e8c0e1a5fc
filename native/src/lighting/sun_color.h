// Stage 4, sun colour (thesis §3.3, DESIGN.md stage 4): confident shadow from K-means on
// luminance intersected with the proxy's shadow ṽ; lit/shadow pairs of similar chrominance found
// by short walks across its boundary; L_sun = per-channel median of eq. 3.5 over all pairs.
#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

#include "core/image.h"
#include "geometry/view_maps.h"
#include "intrinsic/layers.h"

namespace sunshift {

struct SunColorOptions {
  int clusters = 4;                  // K = 4, thesis §3.3
  int kmeans_max_iterations = 100;   // 1-D K-means on luminance: the iteration cap
  double kmeans_tolerance = 1e-7;    // it stops when no centre moves more than this (luminance units)
  int max_walk_px = 30;              // thesis §3.3: walks stop after 30 px
  int penumbra_skip_px = 2;          // first pixels off the boundary are penumbra: not candidates
  int boundary_step_px = 4;          // one boundary sample per 4x4 cell ("sample regularly")
  double max_chroma_distance = 0.03; // rg-chromaticity distance of the pair's implied reflectances
  int chroma_passes = 2;             // re-pairings under the previous pass's L_sun (see FindPairs)
  double depth_jump = 0.05;          // relative depth step between walk pixels = discontinuity
  double normal_jump_deg = 25.0;     // normal change between walk pixels = discontinuity
  double min_sun_cosine = 0.1;       // the lit point must face the sun
  double min_denominator = 1e-5;     // eq. 3.5: |I_s · c_l| below this is rejected
  // Eq. 3.5 needs contrast: per channel the sun's share of the lit pixel,
  // (I_l·E_s − I_s·E_l) / (I_l·E_s), must reach this, else I_l ≈ I_s (a faint or wrong shadow)
  // and the pair returns noise around a far too small L.
  double min_relative_contrast = 0.05;
  size_t min_pairs = 10;             // fewer: not enough evidence, see SunColorEstimate::ok
  // Which candidate of each walk forms the pair: the thesis takes the brightest lit and the
  // darkest shadow pixel; on textured ground (paving joints) that pairs a bright stone with a dark
  // joint and biases L_sun upwards. kMedian takes the median-luminance candidate of each side.
  // Measured on the bundled courtyard (degradation 2): L_sun error 22 % (extreme) -> 13 % (median).
  enum class PairChoice { kExtreme, kMedian };
  PairChoice pair_choice = PairChoice::kMedian;
};

// How one view's 1-D K-means ended (lighting.json sun.estimate.kmeans).
struct KMeansReport {
  size_t values = 0;        // luminances clustered
  int iterations = 0;       // assignment + update rounds run (≤ the cap)
  bool converged = false;   // the last round moved no centre by the tolerance or more
  double last_move = 0;     // largest centre change of the last round
  double rms_residual = 0;  // √(mean (value − its centre)²), the K-means objective; 0 with no values
};

// Per-view inputs: the photo and what the proxy says at each pixel.
struct SunColorView {
  const Image* radiance;       // linear RGB
  const Mask* valid;           // unclipped pixels
  const ViewMaps* maps;        // depth, normals, triangle ids
  const PixelLighting* lighting;
};

struct SunColorEstimate {
  Eigen::Vector3d color = Eigen::Vector3d::Zero();   // L_sun, shading units (irradiance / pi)
  Eigen::Vector3d spread = Eigen::Vector3d::Zero();  // median absolute deviation / median, per channel
  size_t pairs = 0;
  int passes = 0;                                    // pairing passes that produced pairs
  std::vector<size_t> pairs_per_view;
  std::vector<size_t> confident_shadow_pixels;       // per view
  std::vector<KMeansReport> kmeans_per_view;         // the confident masks' luminance clustering
  bool ok = false;                                   // false: fewer than min_pairs pairs
  std::string message;
};

// Also returns, per view, the confident-shadow mask (for reports and tests) when `masks` is set.
SunColorEstimate EstimateSunColor(const std::vector<SunColorView>& views, const SunColorOptions& options = {},
                                  std::vector<Mask>* confident_shadow = nullptr);

// 1-D K-means (Lloyd) with centres initialised at the (k + 0.5)/K quantiles; deterministic. Stops
// when no centre moves by `tolerance` or more, or after `max_iterations` rounds. Returns the
// cluster index per value; `centres` receives the centres (ascending), `report` how it ended.
// Error for clusters < 1, max_iterations < 1 or a tolerance that is not positive and finite.
std::vector<int> KMeans1D(const std::vector<float>& values, int clusters, int max_iterations, double tolerance,
                          std::vector<double>* centres, KMeansReport* report = nullptr);

}  // namespace sunshift
