// Binary shadow labelling of a view's segments (thesis §3.4.1, eq. 3.6–3.16): each segment s has
// two reflectance candidates from the image model, R_s(0) if it is in shadow and R_s(1) if it is in
// light; the labels that make most segments share a reflectance minimise an MRF energy.
//
// All potentials are COSTS (DESIGN.md "Corrections and readings"): cost = 1 − preference, with
// l₁ = 1, l₀ = 0, l_p = 0.8, l_np = 0.2, l_eq = 0.5. Every pairwise term then costs no more for
// equal labels than for different ones (submodular), so an s-t min cut (Boykov–Kolmogorov, via
// Boost.Graph) gives the exact minimum. docs/labelling.md writes the energy out.
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "core/image.h"
#include "intrinsic/segmentation.h"

namespace sunshift {

// ---- Per-segment reflectance candidates -------------------------------------------------------

struct SegmentReflectances {
  std::vector<Eigen::Vector3f> r0;  // R_s(0): per-channel median over the segment's samples, if in shadow
  std::vector<Eigen::Vector3f> r1;  // R_s(1): the same if in light
  std::vector<int> sample_count;    // samples that went into the medians (0 → unknown)
  std::vector<uint8_t> known;       // 1 if sample_count > 0; unknown segments get no unary and no strong edge
  int dropped_border = 0;           // samples within border_px of their segment's boundary
  int dropped_excluded = 0;         // samples on excluded pixels (label -1)
  int dropped_nonfinite = 0;        // samples with a NaN/Inf candidate
};

// Per-segment, per-channel medians of the samples' R(0) and R(1) (e.g. the proxy's vertices
// projected into the view), excluding samples within border_px (Chebyshev distance) of a pixel of
// another segment or of an excluded pixel: "except for points in a 3-pixel wide boundary around
// each cluster" (thesis §3.4.1). Even counts take the mean of the two middle values.
// Throws Error if the three vectors differ in length, a sample lies outside the image, or
// border_px < 0.
SegmentReflectances AggregateSamples(const Segmentation& segmentation,
                                     const std::vector<Eigen::Vector2i>& sample_pixels,
                                     const std::vector<Eigen::Vector3f>& r0, const std::vector<Eigen::Vector3f>& r1,
                                     int border_px = 3);

// D(a, b) of eq. 3.6: the L1 norm over RGB of the log difference, Σ_c |ln(a_c + ε) − ln(b_c + ε)|
// (negative values clamp to 0). Relative, so that a dark material's pairs weigh as much as a bright
// one's (an absolute norm makes dark segments everybody's best partner), and because the image model
// separates R(0) from R(1) by a factor: ln R(0) − ln R(1) = ln(1 + v·S_sun / S_env) whatever the albedo.
float ReflectanceDistance(const Eigen::Vector3f& a, const Eigen::Vector3f& b, float epsilon = 1e-3f);

// ---- Exact minimisation of a submodular binary energy ------------------------------------------

struct PairwiseTerm {
  int s = 0, t = 0;                      // node indices, s != t
  double cost[2][2] = {{0, 0}, {0, 0}};  // cost[x_s][x_t]
};

// E(x) = Σ_s unary[s][x_s] + Σ pairwise cost[x_s][x_t], x ∈ {0, 1}ⁿ.
struct BinaryEnergy {
  std::vector<std::array<double, 2>> unary;  // one per node; its size is the node count
  std::vector<PairwiseTerm> pairwise;
};

// cost[0][0] + cost[1][1] <= cost[0][1] + cost[1][0] (up to 1e-12).
bool IsSubmodular(const PairwiseTerm& term);

double EvaluateEnergy(const BinaryEnergy& energy, const std::vector<uint8_t>& labels);

// Exact minimiser by an s-t min cut (Kolmogorov & Zabih 2004 construction, Boykov–Kolmogorov max
// flow). Label 0 = source side. Among minimisers, a node takes label 1 unless label 0 is forced
// (the source side is the set reachable from the source in the residual graph). Non-submodular
// terms, non-finite costs or bad indices are internal errors (SUNSHIFT_CHECK).
std::vector<uint8_t> MinimizeSubmodular(const BinaryEnergy& energy, double* minimum = nullptr);

// ---- The shadow labelling graph ------------------------------------------------------------------

struct LabellingOptions {
  int k = 5;  // partners per segment for H₀, H₁ and the strong edges (the thesis gives no value)
  int segments_per_partner = 20;  // k used = clamp(known segments / this, 1, k): few segments, fewer partners
  double tau1 = 0.1;              // τ₁ = 0.1, thesis §3.4.1: 90 % confidence for a unary decision
  double tau_c = 0.05;            // τ_c = 0.05, thesis §3.4.1: χ² Lab-histogram distance for a weak edge
  double local_radius = 0.1;      // neighbourhood of the local fallback (eq. 3.12): centroid distance as a
                                  // fraction of the image diagonal (the thesis gives no value)
  float log_epsilon = 1e-3f;      // ε of ReflectanceDistance
  // Potentials, thesis §3.4.1, as preferences; the costs used are 1 − preference.
  double l1 = 1.0;   // l₁: strongly preferred
  double l0 = 0.0;   // l₀: strongly not preferred
  double lp = 0.8;   // l_p: moderately preferred
  double lnp = 0.2;  // l_np: moderately not preferred
  double leq = 0.5;  // l_eq: no preference
};

// Why a segment got its unary term.
enum class UnaryDecision : int8_t {
  kUnknown = 0,      // no samples: constant l_eq, no evidence
  kEqual = 1,        // eq. 3.13: no hypothesis reached 1 − τ₁ confidence
  kShadow = 2,       // eq. 3.10 from the global k best partners
  kLight = 3,        // eq. 3.11
  kShadowLocal = 4,  // eq. 3.12 (local fallback) decided shadow
  kLightLocal = 5,   // eq. 3.12 decided light
};

struct ShadowEnergy {
  BinaryEnergy energy;                   // one node per segment
  std::vector<UnaryDecision> decisions;  // per segment
  std::vector<uint8_t> informative;      // per pairwise term: 1 unless it is the constant l_eq term
  int k = 0;                             // partners per segment actually used
  int strong_edges = 0;                  // eq. 3.14 terms
  int weak_edges = 0;                    // eq. 3.15 terms (neighbours with d_c < τ_c)
  int equal_edges = 0;                   // eq. 3.16 terms (neighbours with d_c >= τ_c), constant
};

// Builds the energy of eq. 3.7 over the segments. stats and reflectances are indexed by segment id
// and must both have segmentation.count entries (Error otherwise); invalid options throw Error.
ShadowEnergy BuildShadowEnergy(const Segmentation& segmentation, const std::vector<SegmentStats>& stats,
                               const SegmentReflectances& reflectances, const LabellingOptions& options = {});

enum class LabellingStatus {
  kLabelled,    // at least one segment had unary evidence
  kNoEvidence,  // no segment had: the view looks shadow-free or entirely in shadow; all unlabelled
};

struct ShadowLabelling {
  std::vector<int8_t> labels;  // per segment: 0 shadow, 1 light, -1 unlabelled
  Image pixel_labels;          // 1 ch: 0 shadow, 1 light, 0.5 excluded or unlabelled
  double energy = 0;           // E of eq. 3.7 (costs) at the returned labels; exact minimum
  int unary_decided = 0;       // segments with a unary decision (global or local)
  int unary_shadow = 0;        // ... of which shadow
  int unary_light = 0;         // ... of which light
  int unary_local = 0;         // ... of all decided, by the local fallback (eq. 3.12)
  int unknown = 0;             // segments without samples
  int unlabelled = 0;          // segments whose component of informative edges has no unary decision
  int k = 0;                   // partners per segment actually used
  int strong_edges = 0, weak_edges = 0, equal_edges = 0;
  LabellingStatus status = LabellingStatus::kLabelled;
  std::string message;  // one line: what was decided, and why when nothing was
};

// Builds the energy, minimises it exactly, and marks as unlabelled (-1, 0.5 in the pixel image)
// every segment whose connected component of informative edges (strong, weak) contains no segment
// with a unary decision: any label would do there, so none is claimed.
ShadowLabelling LabelShadows(const Segmentation& segmentation, const std::vector<SegmentStats>& stats,
                             const SegmentReflectances& reflectances, const LabellingOptions& options = {});

// ---- Labelling with the proxy as prior evidence ---------------------------------------------------
// Beyond the thesis: the proxy's ray-cast ṽ is strong evidence where the proxy is good, and the
// image (reflectance consistency with same-material neighbours) where it is not. The unary of
// each segment adds, to the thesis' eq. 3.10–3.13 costs (scaled by thesis_weight):
//   prior:     prior_weight · (fraction of the segment's pixels whose ṽ disagrees with x)
//   reference: reference_weight · h_x / (h_0 + h_1), h_x = mean of the reference_k smallest
//              D(R_s(x), R_t(y_t)) over the other segments t within reference_radius, y_t the
//              current label of t (the proxy's majority in round 1, then the last cut's)
// and the energy is minimised exactly again for `rounds` rounds (stopping early when no label
// changes). Pairwise terms are the thesis' (eq. 3.14–3.16). docs/labelling.md has the numbers.
struct ProxyPriorOptions {
  double prior_weight = 1.0;
  double thesis_weight = 1.0;
  double reference_weight = 1.0;
  double reference_radius = 0.08;  // centroid distance, fraction of the image diagonal
  int reference_k = 3;
  double reference_cap = 1.5;  // > 0: cost min(h_x, cap) / cap; 0: h_x / (h_0 + h_1)
  int rounds = 3;
  double strong_weight = 0.0;  // scale of the strong (eq. 3.14) pairwise costs: 0, measured
  double weak_weight = 1.0;    // scale of the spatial (eq. 3.15, 3.16) pairwise costs
};

// proxy_shadow: per segment, the fraction of its pixels in the proxy's shadow (ṽ < 0.5), in
// [0, 1] (Error otherwise, or for a size other than segmentation.count). Every segment gets a
// label (the prior is evidence everywhere); `unary_decided` counts the thesis' decisions.
ShadowLabelling LabelShadowsWithPrior(const Segmentation& segmentation, const std::vector<SegmentStats>& stats,
                                      const SegmentReflectances& reflectances, const std::vector<float>& proxy_shadow,
                                      const LabellingOptions& options = {}, const ProxyPriorOptions& prior = {});

}  // namespace sunshift
