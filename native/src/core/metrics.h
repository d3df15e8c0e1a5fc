// Accuracy metrics of DESIGN.md "Ground truth and metrics". Pure functions on images + masks.
#pragma once

#include <Eigen/Core>

#include "core/image.h"

namespace sunshift {

struct LmseOptions {
  int window = 20;  // Grosse et al. 2009: 20x20 windows ...
  int stride = 10;  // ... every 10 pixels
};

// Local scale-invariant MSE (Grosse et al., ICCV 2009): per window and channel, the squared error
// after the best scale α = Σ g·e / Σ e², summed over windows, divided by the same sum for an
// all-zero estimate (Σ g²). 0 for a perfect estimate (up to a per-window scale), 1 for all-zero.
// Only pixels with mask != 0 count. Returns 0 when the ground truth is zero everywhere it counts.
double Lmse(const Image& estimate, const Image& truth, const Mask& mask, const LmseOptions& options = {});

// MSE over masked pixels after the best global per-channel scale.
double ScaleInvariantMse(const Image& estimate, const Image& truth, const Mask& mask);

struct MaskScores {
  double precision = 0, recall = 0, f1 = 0, iou = 0;
  size_t true_positive = 0, false_positive = 0, false_negative = 0, true_negative = 0;
};

// Scores a binary detection (predicted != 0) against truth (!= 0) on masked pixels. When neither
// has a positive pixel the detection is perfect (all scores 1); other empty denominators give 0.
MaskScores ScoreMasks(const Mask& predicted, const Mask& truth, const Mask& mask);

// Peak signal-to-noise ratio over masked pixels, 10 log10(peak² / MSE), capped at 100 dB.
// srgb: both images are clamped to [0, 1] and sRGB-encoded first.
double Psnr(const Image& estimate, const Image& truth, const Mask& mask, bool srgb, double peak = 1.0);

struct ColorError {
  double relative = 0;       // ‖L − L_gt‖ / ‖L_gt‖
  double angle_deg = 0;      // angle between the RGB vectors (chromaticity error)
};
ColorError CompareColors(const Eigen::Vector3d& estimate, const Eigen::Vector3d& truth);

}  // namespace sunshift
