#include "core/metrics.h"

#include <algorithm>
#include <cmath>

#include "core/color.h"
#include "core/error.h"

namespace sunshift {
namespace {

void CheckSameShape(const Image& a, const Image& b, const Mask& mask, const char* what) {
  if (!a.SameSize(b) || a.channels() != b.channels() || a.width() != mask.width() ||
      a.height() != mask.height())
    throw Error(Format(what, ": estimate ", a.width(), "x", a.height(), "x", a.channels(), ", truth ",
                       b.width(), "x", b.height(), "x", b.channels(), " and mask ", mask.width(), "x",
                       mask.height(), " differ in size"));
}

// Σ (g − α e)² with α = Σ g e / Σ e² (α = 0 when Σ e² is tiny, as in Grosse et al.'s code).
double ScaledSquaredError(double ge, double ee, double gg) {
  const double alpha = ee > 1e-12 ? ge / ee : 0.0;
  return std::max(0.0, gg - 2.0 * alpha * ge + alpha * alpha * ee);
}

}  // namespace

double Lmse(const Image& estimate, const Image& truth, const Mask& mask, const LmseOptions& options) {
  CheckSameShape(estimate, truth, mask, "LMSE");
  if (options.window <= 0 || options.stride <= 0) throw Error("LMSE: window and stride must be positive");
  const int w = truth.width(), h = truth.height(), channels = truth.channels();
  double error = 0.0, zero_error = 0.0;
  // Windows start every `stride` pixels; the last row/column of windows is clipped to the image.
  for (int y0 = 0; y0 < std::max(1, h - options.window + options.stride); y0 += options.stride)
    for (int x0 = 0; x0 < std::max(1, w - options.window + options.stride); x0 += options.stride) {
      const int y1 = std::min(h, y0 + options.window), x1 = std::min(w, x0 + options.window);
      for (int c = 0; c < channels; ++c) {
        double ge = 0, ee = 0, gg = 0;
        for (int y = y0; y < y1; ++y)
          for (int x = x0; x < x1; ++x) {
            if (!mask.at(x, y)) continue;
            const double g = truth.at(x, y, c), e = estimate.at(x, y, c);
            ge += g * e;
            ee += e * e;
            gg += g * g;
          }
        error += ScaledSquaredError(ge, ee, gg);
        zero_error += gg;
      }
    }
  return zero_error > 0.0 ? error / zero_error : 0.0;
}

double ScaleInvariantMse(const Image& estimate, const Image& truth, const Mask& mask) {
  CheckSameShape(estimate, truth, mask, "si-MSE");
  double error = 0.0;
  size_t count = 0;
  for (int c = 0; c < truth.channels(); ++c) {
    double ge = 0, ee = 0, gg = 0;
    size_t n = 0;
    for (int y = 0; y < truth.height(); ++y)
      for (int x = 0; x < truth.width(); ++x) {
        if (!mask.at(x, y)) continue;
        const double g = truth.at(x, y, c), e = estimate.at(x, y, c);
        ge += g * e;
        ee += e * e;
        gg += g * g;
        ++n;
      }
    error += ScaledSquaredError(ge, ee, gg);
    count += n;
  }
  return count > 0 ? error / static_cast<double>(count) : 0.0;
}

MaskScores ScoreMasks(const Mask& predicted, const Mask& truth, const Mask& mask) {
  if (!predicted.SameSize(truth) || !predicted.SameSize(mask))
    throw Error("mask scores: predicted, truth and valid masks differ in size");
  MaskScores s;
  for (size_t i = 0; i < truth.values().size(); ++i) {
    if (!mask.values()[i]) continue;
    const bool p = predicted.values()[i] != 0, t = truth.values()[i] != 0;
    s.true_positive += p && t;
    s.false_positive += p && !t;
    s.false_negative += !p && t;
    s.true_negative += !p && !t;
  }
  const double tp = static_cast<double>(s.true_positive);
  if (s.true_positive + s.false_positive + s.false_negative == 0) {
    s.precision = s.recall = s.f1 = s.iou = 1.0;  // nothing to detect and nothing detected
    return s;
  }
  s.precision = s.true_positive + s.false_positive > 0 ? tp / (s.true_positive + s.false_positive) : 0.0;
  s.recall = s.true_positive + s.false_negative > 0 ? tp / (s.true_positive + s.false_negative) : 0.0;
  s.f1 = s.precision + s.recall > 0 ? 2.0 * s.precision * s.recall / (s.precision + s.recall) : 0.0;
  s.iou = tp / (s.true_positive + s.false_positive + s.false_negative);
  return s;
}

double Psnr(const Image& estimate, const Image& truth, const Mask& mask, bool srgb, double peak) {
  CheckSameShape(estimate, truth, mask, "PSNR");
  constexpr double kMaxPsnr = 100.0;
  double sum = 0.0;
  size_t n = 0;
  for (int y = 0; y < truth.height(); ++y)
    for (int x = 0; x < truth.width(); ++x) {
      if (!mask.at(x, y)) continue;
      for (int c = 0; c < truth.channels(); ++c) {
        double e = estimate.at(x, y, c), g = truth.at(x, y, c);
        if (srgb) {
          e = LinearToSrgb(static_cast<float>(e));
          g = LinearToSrgb(static_cast<float>(g));
        }
        sum += (e - g) * (e - g);
        ++n;
      }
    }
  if (n == 0) return 0.0;
  const double mse = sum / static_cast<double>(n);
  if (!(mse > 0.0)) return kMaxPsnr;
  return std::min(kMaxPsnr, 10.0 * std::log10(peak * peak / mse));
}

ColorError CompareColors(const Eigen::Vector3d& estimate, const Eigen::Vector3d& truth) {
  ColorError out;
  const double truth_norm = truth.norm(), estimate_norm = estimate.norm();
  out.relative = truth_norm > 0.0 ? (estimate - truth).norm() / truth_norm : estimate_norm;
  if (truth_norm > 0.0 && estimate_norm > 0.0) {
    const double cosine = std::clamp(estimate.dot(truth) / (truth_norm * estimate_norm), -1.0, 1.0);
    out.angle_deg = std::acos(cosine) * 180.0 / M_PI;
  } else {
    out.angle_deg = truth_norm == estimate_norm ? 0.0 : 90.0;
  }
  return out;
}

}  // namespace sunshift
