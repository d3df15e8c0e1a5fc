// Over-segmentation of a view into small regions of uniform colour, the nodes of the shadow
// labelling graph (thesis §3.4.1, Fig. 3.5): mean-shift in (L, a, b, x, y) as in the thesis
// (Comaniciu & Meer 2002) and SLIC (Achanta et al. 2012) as the alternative; plus the per-segment
// statistics the labelling needs (size, centroid, 4-connected neighbours, Lab histograms).
//
// Both segmenters are deterministic (same input → same labels, whatever the thread count), give
// 4-connected segments numbered 0..count-1 in raster order of their first pixel, and leave pixels
// with mask 0 or a non-finite value at -1.
#pragma once

#include <Eigen/Core>
#include <vector>

#include "core/image.h"

namespace sunshift {

struct Segmentation {
  ImageI labels;  // segment id per pixel in [0, count); -1 = excluded (mask 0 or non-finite)
  int count = 0;  // number of segments
};

// CIE L*a*b* (D65 white) of a linear RGB value with sRGB/Rec.709 primaries. This is the Lab of the
// photo as displayed (the sRGB encoding is undone, not fed to the XYZ matrix as EDISON does with
// bytes). white_level is the linear value that maps to L = 100; brighter values give L > 100.
// Lives here, not in core/color.h: only the segmentation and its statistics work in Lab.
Eigen::Vector3f LinearRgbToLab(float r, float g, float b, float white_level = 1.0f);

struct MeanShiftOptions {
  double spatial_bandwidth_px = 7.0;  // h_s, EDISON's default (Comaniciu & Meer 2002)
  double range_bandwidth_lab = 6.5;   // h_r in Lab units, EDISON's default
  int min_region_px = 20;             // smaller regions merge into their most similar neighbour (EDISON)
  double connect_distance = 0.5;      // 4-neighbours whose modes are closer than this × h_r share a region
  double basin_radius = 0.5;          // basin-of-attraction speed-up (× bandwidths); 0 = every pixel climbs alone
  double tolerance = 0.1;             // stop when a mean-shift step is below this (× bandwidths): EDISON's
                                      // ε = 0.01 bounds the squared step
  int max_iterations = 100;           // per trajectory
  int tile_px = 64;                   // speed-up state is per tile: tiles run in parallel, deterministically
  float white_level = 1.0f;           // linear value mapped to Lab white
};

// Mean-shift filtering with a flat spatial disk (radius h_s) × flat range ball (radius h_r) kernel,
// then regions of 4-connected pixels with close modes, then small-region pruning.
// Throws Error if the image has fewer than 3 channels or the mask has another size.
// An empty mask means every pixel is valid.
Segmentation MeanShiftSegment(const Image& linear_rgb, const Mask& mask, const MeanShiftOptions& options = {});

struct SlicOptions {
  int region_size_px = 12;    // S, grid step of the initial centres (Achanta et al. 2012)
  double compactness = 10.0;  // m: weight of the spatial term against Lab distance (Achanta et al.: 10)
  int iterations = 10;        // assignment/update rounds (Achanta et al.: 10 suffice)
  int min_region_px = 0;      // smaller connected pieces merge into their neighbour; 0 → S²/4
  float white_level = 1.0f;   // linear value mapped to Lab white
};

// SLIC superpixels: D² = d_lab² + (m / S)² d_xy² to the centres of the 3×3 surrounding grid cells,
// then connectivity enforcement. Same errors as MeanShiftSegment.
Segmentation SlicSegment(const Image& linear_rgb, const Mask& mask, const SlicOptions& options = {});

struct SegmentStatsOptions {
  int histogram_bins = 10;        // bins per Lab channel
  float l_range[2] = {0, 100};    // L* range of the histogram (values outside go to the end bins)
  float ab_range[2] = {-60, 60};  // a*, b* range (outdoor colours stay well inside)
  float white_level = 1.0f;       // as for the segmenters
};

struct SegmentStats {
  int pixel_count = 0;
  Eigen::Vector2f centroid_px = Eigen::Vector2f::Zero();  // mean (x, y) of the pixels
  Eigen::Vector3f mean_lab = Eigen::Vector3f::Zero();
  std::vector<int> neighbours;  // 4-connected adjacent segments, sorted, unique
  // Three marginal Lab histograms (L, a, b) concatenated, bins each, each summing to 1. A value
  // splits linearly between its two nearest bin centres, so noise across a bin edge moves mass
  // smoothly instead of all at once.
  std::vector<float> histogram;
};

// Statistics of every segment, indexed by segment id. Throws Error if the image size differs.
std::vector<SegmentStats> ComputeSegmentStats(const Segmentation& segmentation, const Image& linear_rgb,
                                              const SegmentStatsOptions& options = {});

// χ² histogram distance ½ Σ (h − g)² / (h + g), averaged over the three marginals: 0 for equal
// histograms, 1 for disjoint ones. Throws Error if the sizes differ.
double ChiSquaredDistance(const std::vector<float>& h, const std::vector<float>& g);

}  // namespace sunshift
