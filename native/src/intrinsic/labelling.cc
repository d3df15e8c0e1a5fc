#include "intrinsic/labelling.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <numeric>
#include <tuple>
#include <utility>

#include "core/error.h"
#include "core/median.h"

// GCC 12 reports a false -Wmaybe-uninitialized inside Boost.Graph's edge iterator (boost::optional).
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#include <boost/graph/adjacency_list.hpp>
#include <boost/graph/boykov_kolmogorov_max_flow.hpp>
#pragma GCC diagnostic pop

namespace sunshift {

SegmentReflectances AggregateSamples(const Segmentation& segmentation,
                                     const std::vector<Eigen::Vector2i>& sample_pixels,
                                     const std::vector<Eigen::Vector3f>& r0, const std::vector<Eigen::Vector3f>& r1,
                                     int border_px) {
  if (sample_pixels.size() != r0.size() || sample_pixels.size() != r1.size())
    throw Error(Format("AggregateSamples: ", sample_pixels.size(), " sample pixels but ", r0.size(), " R(0) and ",
                       r1.size(), " R(1) values; expected one of each per sample"));
  if (border_px < 0) throw Error(Format("AggregateSamples: border_px must be >= 0, got ", border_px));
  const ImageI& labels = segmentation.labels;
  const int w = labels.width(), h = labels.height();
  const int count = segmentation.count;

  SegmentReflectances out;
  out.r0.assign(count, Eigen::Vector3f::Zero());
  out.r1.assign(count, Eigen::Vector3f::Zero());
  out.sample_count.assign(count, 0);
  out.known.assign(count, 0);

  // Segment of every kept sample (-1 dropped), then samples bucketed per segment.
  std::vector<int> segment_of(sample_pixels.size(), -1);
  for (size_t i = 0; i < sample_pixels.size(); ++i) {
    const int x = sample_pixels[i].x(), y = sample_pixels[i].y();
    if (x < 0 || y < 0 || x >= w || y >= h)
      throw Error(
          Format("AggregateSamples: sample ", i, " at (", x, ", ", y, ") is outside the ", w, "x", h, " image"));
    const int s = labels.at(x, y);
    if (s < 0) {
      ++out.dropped_excluded;
      continue;
    }
    SUNSHIFT_CHECK(s < count);
    if (!r0[i].allFinite() || !r1[i].allFinite()) {
      ++out.dropped_nonfinite;
      continue;
    }
    bool near_boundary = false;
    for (int qy = std::max(0, y - border_px); qy <= std::min(h - 1, y + border_px) && !near_boundary; ++qy)
      for (int qx = std::max(0, x - border_px); qx <= std::min(w - 1, x + border_px); ++qx)
        if (labels.at(qx, qy) != s) {
          near_boundary = true;
          break;
        }
    if (near_boundary) {
      ++out.dropped_border;
      continue;
    }
    segment_of[i] = s;
    ++out.sample_count[s];
  }

  std::vector<size_t> start(count + 1, 0);
  for (int s = 0; s < count; ++s) start[s + 1] = start[s] + out.sample_count[s];
  std::vector<size_t> order(start[count]);
  std::vector<size_t> fill(start.begin(), start.end() - 1);
  for (size_t i = 0; i < segment_of.size(); ++i)
    if (segment_of[i] >= 0) order[fill[segment_of[i]]++] = i;

  tbb::parallel_for(0, count, [&](int s) {
    if (out.sample_count[s] == 0) return;
    out.known[s] = 1;
    std::vector<float> values(out.sample_count[s]);
    for (int c = 0; c < 3; ++c) {
      for (size_t j = start[s]; j < start[s + 1]; ++j) values[j - start[s]] = r0[order[j]][c];
      out.r0[s][c] = Median(&values);
      for (size_t j = start[s]; j < start[s + 1]; ++j) values[j - start[s]] = r1[order[j]][c];
      out.r1[s][c] = Median(&values);
    }
  });
  return out;
}

namespace {

Eigen::Vector3f LogReflectance(const Eigen::Vector3f& r, float epsilon) {
  return (r.cwiseMax(0.0f).array() + epsilon).log().matrix();
}

}  // namespace

float ReflectanceDistance(const Eigen::Vector3f& a, const Eigen::Vector3f& b, float epsilon) {
  return (LogReflectance(a, epsilon) - LogReflectance(b, epsilon)).cwiseAbs().sum();
}

// ---- Min cut ----------------------------------------------------------------------------------

bool IsSubmodular(const PairwiseTerm& term) {
  return term.cost[0][0] + term.cost[1][1] <= term.cost[0][1] + term.cost[1][0] + 1e-12;
}

double EvaluateEnergy(const BinaryEnergy& energy, const std::vector<uint8_t>& labels) {
  SUNSHIFT_CHECK(labels.size() == energy.unary.size());
  double e = 0;
  for (size_t s = 0; s < labels.size(); ++s) e += energy.unary[s][labels[s] ? 1 : 0];
  for (const PairwiseTerm& term : energy.pairwise) e += term.cost[labels[term.s] ? 1 : 0][labels[term.t] ? 1 : 0];
  return e;
}

std::vector<uint8_t> MinimizeSubmodular(const BinaryEnergy& energy, double* minimum) {
  const int n = static_cast<int>(energy.unary.size());
  // Reparametrise (Kolmogorov & Zabih 2004): with A..D = cost[0][0], cost[0][1], cost[1][0], cost[1][1],
  //   φ(x_s, x_t) = A + (C − A) x_s + (D − C) x_t + (B + C − A − D)(1 − x_s) x_t,
  // the last factor being a non-negative arc s → t, cut when s is on the source side (x_s = 0) and
  // t on the sink side (x_t = 1).
  double constant = 0;
  std::vector<double> cost0(n), cost1(n);
  for (int s = 0; s < n; ++s) {
    SUNSHIFT_CHECK(std::isfinite(energy.unary[s][0]) && std::isfinite(energy.unary[s][1]));
    cost0[s] = energy.unary[s][0];
    cost1[s] = energy.unary[s][1];
  }
  struct Arc {
    int u, v;         // u < v
    double forward;   // capacity u → v
    double backward;  // capacity v → u
  };
  std::vector<Arc> arcs;
  arcs.reserve(energy.pairwise.size());
  for (const PairwiseTerm& term : energy.pairwise) {
    SUNSHIFT_CHECK(term.s >= 0 && term.s < n && term.t >= 0 && term.t < n && term.s != term.t);
    const double a = term.cost[0][0], b = term.cost[0][1], c = term.cost[1][0], d = term.cost[1][1];
    SUNSHIFT_CHECK(std::isfinite(a) && std::isfinite(b) && std::isfinite(c) && std::isfinite(d));
    SUNSHIFT_CHECK(IsSubmodular(term));
    constant += a;
    cost1[term.s] += c - a;
    cost1[term.t] += d - c;
    const double lambda = std::max(0.0, b + c - a - d);
    if (lambda == 0) continue;
    if (term.s < term.t)
      arcs.push_back({term.s, term.t, lambda, 0.0});
    else
      arcs.push_back({term.t, term.s, 0.0, lambda});
  }
  std::sort(arcs.begin(), arcs.end(),
            [](const Arc& x, const Arc& y) { return std::tie(x.u, x.v) < std::tie(y.u, y.v); });

  using Traits = boost::adjacency_list_traits<boost::vecS, boost::vecS, boost::directedS>;
  using Edge = Traits::edge_descriptor;
  using Graph = boost::adjacency_list<boost::vecS, boost::vecS, boost::directedS, boost::no_property,
                                      boost::property<boost::edge_capacity_t, double,
                                                      boost::property<boost::edge_residual_capacity_t, double,
                                                                      boost::property<boost::edge_reverse_t, Edge>>>>;
  Graph graph(n + 2);
  const int source = n, sink = n + 1;
  auto capacity = boost::get(boost::edge_capacity, graph);
  auto residual = boost::get(boost::edge_residual_capacity, graph);
  auto reverse = boost::get(boost::edge_reverse, graph);
  const auto add_pair = [&](int u, int v, double cap_uv, double cap_vu) {
    const Edge e = boost::add_edge(u, v, graph).first;
    const Edge r = boost::add_edge(v, u, graph).first;
    capacity[e] = cap_uv;
    capacity[r] = cap_vu;
    reverse[e] = r;
    reverse[r] = e;
  };
  for (size_t i = 0; i < arcs.size();) {
    // Parallel terms on one pair become one pair of arcs.
    Arc sum = arcs[i++];
    while (i < arcs.size() && arcs[i].u == sum.u && arcs[i].v == sum.v) {
      sum.forward += arcs[i].forward;
      sum.backward += arcs[i].backward;
      ++i;
    }
    add_pair(sum.u, sum.v, sum.forward, sum.backward);
  }
  for (int s = 0; s < n; ++s) {
    // Label 1 (sink side) cuts source → s; label 0 cuts s → sink.
    const double m = std::min(cost0[s], cost1[s]);
    constant += m;
    if (cost1[s] - m > 0) add_pair(source, s, cost1[s] - m, 0.0);
    if (cost0[s] - m > 0) add_pair(s, sink, cost0[s] - m, 0.0);
  }

  std::vector<boost::default_color_type> color(n + 2);
  std::vector<Edge> predecessor(n + 2);
  std::vector<long> distance(n + 2);
  const auto index = boost::get(boost::vertex_index, graph);
  const double flow = boost::boykov_kolmogorov_max_flow(
      graph, capacity, residual, reverse, boost::make_iterator_property_map(predecessor.begin(), index),
      boost::make_iterator_property_map(color.begin(), index),
      boost::make_iterator_property_map(distance.begin(), index), index, source, sink);

  // Black = the source tree at termination = the nodes reachable from the source: label 0.
  std::vector<uint8_t> labels(n);
  for (int s = 0; s < n; ++s) labels[s] = color[s] == boost::black_color ? 0 : 1;
  const double e = EvaluateEnergy(energy, labels);
  // Max-flow/min-cut duality: the cut's energy equals the reparametrisation's constant + the flow.
  SUNSHIFT_CHECK(std::abs(constant + flow - e) <= 1e-6 * (1.0 + std::abs(e)));
  if (minimum) *minimum = e;
  return labels;
}

// ---- The labelling graph ---------------------------------------------------------------------

namespace {

// Sum of the k smallest values of v (all of them if fewer); v is reordered.
double SumOfSmallest(std::vector<float>* v, int k) {
  const size_t m = std::min(v->size(), static_cast<size_t>(k));
  if (m == 0) return 0;
  std::nth_element(v->begin(), v->begin() + (m - 1), v->end());
  double sum = 0;
  for (size_t i = 0; i < m; ++i) sum += (*v)[i];
  return sum;
}

}  // namespace

ShadowEnergy BuildShadowEnergy(const Segmentation& segmentation, const std::vector<SegmentStats>& stats,
                               const SegmentReflectances& reflectances, const LabellingOptions& options) {
  const int n = segmentation.count;
  if (static_cast<int>(stats.size()) != n || static_cast<int>(reflectances.r0.size()) != n ||
      static_cast<int>(reflectances.r1.size()) != n || static_cast<int>(reflectances.known.size()) != n)
    throw Error(Format("shadow labelling: ", n, " segments but ", stats.size(), " stats and ", reflectances.r0.size(),
                       "/", reflectances.r1.size(), "/", reflectances.known.size(), " reflectance entries"));
  if (options.k < 1 || options.segments_per_partner < 1 || !(options.tau1 > 0 && options.tau1 <= 0.5) ||
      !(options.tau_c >= 0) || !(options.local_radius >= 0) || !(options.log_epsilon > 0))
    throw Error(
        Format("shadow labelling: need k >= 1, segments_per_partner >= 1, 0 < τ₁ <= 0.5, τ_c >= 0, local_radius >= 0, "
               "ε > 0; got k = ",
               options.k, ", τ₁ = ", options.tau1, ", τ_c = ", options.tau_c, ", local_radius = ", options.local_radius,
               ", ε = ", options.log_epsilon));
  // Costs = 1 − preference. Submodular iff equal labels cost no more than different ones.
  const double strong_equal = 1 - options.l1, strong_different = 1 - options.l0;  // eq. 3.14
  const double weak_equal = 1 - options.lp, weak_different = 1 - options.lnp;     // eq. 3.15
  const double no_preference = 1 - options.leq;                                   // eq. 3.13, 3.16
  if (!(strong_equal <= strong_different) || !(weak_equal <= weak_different))
    throw Error(Format(
        "shadow labelling: potentials must satisfy l₁ >= l₀ and l_p >= l_np (submodular energy); got l₁ = ", options.l1,
        ", l₀ = ", options.l0, ", l_p = ", options.lp, ", l_np = ", options.lnp));

  ShadowEnergy out;
  out.energy.unary.assign(n, {no_preference, no_preference});
  out.decisions.assign(n, UnaryDecision::kUnknown);

  std::vector<int> known;
  for (int s = 0; s < n; ++s)
    if (reflectances.known[s]) known.push_back(s);
  const int m = static_cast<int>(known.size());
  // ln R once per segment: D of eq. 3.6 is then an L1 distance (ReflectanceDistance, precomputed).
  std::vector<Eigen::Vector3f> r0(m), r1(m);
  for (int i = 0; i < m; ++i) {
    r0[i] = LogReflectance(reflectances.r0[known[i]], options.log_epsilon);
    r1[i] = LogReflectance(reflectances.r1[known[i]], options.log_epsilon);
  }
  const auto distance = [](const Eigen::Vector3f& a, const Eigen::Vector3f& b) { return (a - b).cwiseAbs().sum(); };
  const double diagonal = std::hypot(segmentation.labels.width(), segmentation.labels.height());
  const float radius2 = static_cast<float>(std::pow(options.local_radius * diagonal, 2));

  // With few segments the k best partners must include unrelated materials and the ratio test of
  // eq. 3.8–3.12 can never pass: use at most one partner per segments_per_partner segments.
  const int k = std::clamp(m / options.segments_per_partner, 1, options.k);
  out.k = k;

  // Per known segment: the unary decision (eq. 3.8–3.13) and its k strong partners (eq. 3.14).
  std::vector<std::vector<int>> partners(m);
  tbb::parallel_for(0, m, [&](int i) {
    std::vector<float> d01, d10, d01_local, d10_local;
    std::vector<std::pair<float, int>> same;
    d01.reserve(m);
    d10.reserve(m);
    same.reserve(m);
    const Eigen::Vector2f centre = stats[known[i]].centroid_px;
    for (int j = 0; j < m; ++j) {
      if (j == i) continue;
      const float a = distance(r0[i], r1[j]);  // D₀₁(s, t): s in shadow, t in light
      const float b = distance(r1[i], r0[j]);  // D₁₀(s, t)
      d01.push_back(a);
      d10.push_back(b);
      // A strong-edge candidate only if equal labels explain the pair at least as well as different
      // ones; otherwise, with few segments, the k "best" could be the other-visibility twins.
      const float d_same = std::min(distance(r0[i], r0[j]), distance(r1[i], r1[j]));
      if (d_same <= std::min(a, b)) same.emplace_back(d_same, j);
      if ((stats[known[j]].centroid_px - centre).squaredNorm() <= radius2) {
        d01_local.push_back(a);
        d10_local.push_back(b);
      }
    }
    const double h0 = SumOfSmallest(&d01, k);  // eq. 3.8: evidence for "s in shadow"
    const double h1 = SumOfSmallest(&d10, k);  // eq. 3.9: evidence for "s in light"
    UnaryDecision decision = UnaryDecision::kEqual;
    if (h0 + h1 > 0 && h0 / (h0 + h1) < options.tau1) {
      decision = UnaryDecision::kShadow;
    } else if (h0 + h1 > 0 && h1 / (h0 + h1) < options.tau1) {
      decision = UnaryDecision::kLight;
    } else if (!d01_local.empty()) {
      // Eq. 3.12: complement the global candidates with the k best within the neighbourhood.
      const double h0_local = SumOfSmallest(&d01_local, k);
      const double h1_local = SumOfSmallest(&d10_local, k);
      const double total = h0 + h1 + h0_local + h1_local;
      if (total > 0 && (h0 + h0_local) / total < options.tau1)
        decision = UnaryDecision::kShadowLocal;
      else if (total > 0 && (h1 + h1_local) / total < options.tau1)
        decision = UnaryDecision::kLightLocal;
    }
    out.decisions[known[i]] = decision;
    // k partners with the smallest min(D₀₀, D₁₁); ties by index so the graph is deterministic.
    const size_t count = std::min(same.size(), static_cast<size_t>(k));
    std::partial_sort(same.begin(), same.begin() + count, same.end());
    for (size_t p = 0; p < count; ++p) partners[i].push_back(known[same[p].second]);
  });

  for (int s = 0; s < n; ++s) {
    auto& u = out.energy.unary[s];
    switch (out.decisions[s]) {
      case UnaryDecision::kShadow:
      case UnaryDecision::kShadowLocal:  // eq. 3.10: shadow preferred (l₁ for x = 0, l₀ for x = 1)
        u = {1 - options.l1, 1 - options.l0};
        break;
      case UnaryDecision::kLight:
      case UnaryDecision::kLightLocal:  // eq. 3.11
        u = {1 - options.l0, 1 - options.l1};
        break;
      case UnaryDecision::kEqual:  // eq. 3.13
      case UnaryDecision::kUnknown:
        u = {no_preference, no_preference};
        break;
    }
  }

  const auto add_term = [&](int s, int t, double equal, double different, bool informative) {
    PairwiseTerm term;
    term.s = s;
    term.t = t;
    term.cost[0][0] = term.cost[1][1] = equal;
    term.cost[0][1] = term.cost[1][0] = different;
    SUNSHIFT_CHECK(IsSubmodular(term));  // every pairwise term favours equal labels
    out.energy.pairwise.push_back(term);
    out.informative.push_back(informative ? 1 : 0);
  };

  // Strong edges (eq. 3.14): one term per unordered pair, even if both ends chose each other.
  std::vector<std::pair<int, int>> strong;
  for (int i = 0; i < m; ++i)
    for (int t : partners[i]) strong.emplace_back(std::min(known[i], t), std::max(known[i], t));
  std::sort(strong.begin(), strong.end());
  strong.erase(std::unique(strong.begin(), strong.end()), strong.end());
  for (const auto& [s, t] : strong) add_term(s, t, strong_equal, strong_different, true);
  out.strong_edges = static_cast<int>(strong.size());

  // Weak edges between spatial neighbours (eq. 3.15), or the constant l_eq (eq. 3.16).
  for (int s = 0; s < n; ++s)
    for (int t : stats[s].neighbours) {
      if (t <= s) continue;
      SUNSHIFT_CHECK(t < n);
      const bool similar = stats[s].pixel_count > 0 && stats[t].pixel_count > 0 &&
                           ChiSquaredDistance(stats[s].histogram, stats[t].histogram) < options.tau_c;
      if (similar) {
        add_term(s, t, weak_equal, weak_different, true);
        ++out.weak_edges;
      } else {
        add_term(s, t, no_preference, no_preference, false);
        ++out.equal_edges;
      }
    }
  return out;
}

ShadowLabelling LabelShadows(const Segmentation& segmentation, const std::vector<SegmentStats>& stats,
                             const SegmentReflectances& reflectances, const LabellingOptions& options) {
  const ShadowEnergy graph = BuildShadowEnergy(segmentation, stats, reflectances, options);
  const int n = segmentation.count;
  ShadowLabelling out;
  const std::vector<uint8_t> solution = MinimizeSubmodular(graph.energy, &out.energy);
  out.k = graph.k;
  out.strong_edges = graph.strong_edges;
  out.weak_edges = graph.weak_edges;
  out.equal_edges = graph.equal_edges;

  // Components of the informative edges; one without a decided node has no evidence at all.
  std::vector<int> parent(n);
  std::iota(parent.begin(), parent.end(), 0);
  const auto find = [&](int s) {
    while (parent[s] != s) s = parent[s] = parent[parent[s]];
    return s;
  };
  for (size_t e = 0; e < graph.energy.pairwise.size(); ++e)
    if (graph.informative[e]) {
      const int a = find(graph.energy.pairwise[e].s), b = find(graph.energy.pairwise[e].t);
      if (a != b) parent[std::max(a, b)] = std::min(a, b);
    }
  std::vector<uint8_t> component_decided(n, 0);
  for (int s = 0; s < n; ++s) {
    const UnaryDecision d = graph.decisions[s];
    if (d == UnaryDecision::kUnknown) ++out.unknown;
    if (d == UnaryDecision::kUnknown || d == UnaryDecision::kEqual) continue;
    ++out.unary_decided;
    const bool shadow = d == UnaryDecision::kShadow || d == UnaryDecision::kShadowLocal;
    ++(shadow ? out.unary_shadow : out.unary_light);
    if (d == UnaryDecision::kShadowLocal || d == UnaryDecision::kLightLocal) ++out.unary_local;
    component_decided[find(s)] = 1;
  }
  out.labels.assign(n, -1);
  for (int s = 0; s < n; ++s) {
    if (component_decided[find(s)])
      out.labels[s] = static_cast<int8_t>(solution[s]);
    else
      ++out.unlabelled;
  }

  const ImageI& labels = segmentation.labels;
  out.pixel_labels.Resize(labels.width(), labels.height(), 1, 0.5f);
  for (size_t i = 0; i < labels.pixel_count(); ++i) {
    const int s = labels.data()[i];
    if (s >= 0 && out.labels[s] >= 0) out.pixel_labels.data()[i] = static_cast<float>(out.labels[s]);
  }

  if (out.unary_decided == 0) {
    out.status = LabellingStatus::kNoEvidence;
    out.message = Format("no segment of ", n, " (", n - out.unknown,
                         " with samples) has a confident unary term (τ₁ = ", options.tau1,
                         "): the view looks shadow-free or entirely in shadow; all segments left unlabelled");
  } else {
    out.message =
        Format(out.unary_decided, " of ", n, " segments decided by the unary term (", out.unary_shadow, " shadow, ",
               out.unary_light, " light, ", out.unary_local, " by the local fallback); ", out.unknown,
               " without samples; ", out.unlabelled, " unlabelled; k = ", out.k, "; energy ", out.energy);
  }
  return out;
}

ShadowLabelling LabelShadowsWithPrior(const Segmentation& segmentation, const std::vector<SegmentStats>& stats,
                                      const SegmentReflectances& reflectances, const std::vector<float>& proxy_shadow,
                                      const LabellingOptions& options, const ProxyPriorOptions& prior) {
  const int n = segmentation.count;
  if (static_cast<int>(proxy_shadow.size()) != n)
    throw Error(Format("shadow labelling: ", n, " segments but ", proxy_shadow.size(), " proxy shadow fractions"));
  for (float f : proxy_shadow)
    if (!(f >= 0.0f && f <= 1.0f)) throw Error(Format("shadow labelling: proxy shadow fraction ", f, " not in [0, 1]"));
  if (!(prior.prior_weight >= 0) || !(prior.thesis_weight >= 0) || !(prior.reference_weight >= 0) ||
      !(prior.reference_radius >= 0) || prior.reference_k < 1 || prior.rounds < 1)
    throw Error("shadow labelling: prior options need weights >= 0, reference_radius >= 0, reference_k >= 1, rounds >= 1");
  const ShadowEnergy graph = BuildShadowEnergy(segmentation, stats, reflectances, options);
  BinaryEnergy energy = graph.energy;
  // Strong edges come first in the pairwise list (BuildShadowEnergy), then the spatial ones.
  for (int e = 0; e < graph.strong_edges; ++e)
    for (auto& row : energy.pairwise[static_cast<size_t>(e)].cost)
      for (double& c : row) c *= prior.strong_weight;
  for (size_t e = static_cast<size_t>(graph.strong_edges); e < energy.pairwise.size(); ++e)
    for (auto& row : energy.pairwise[e].cost)
      for (double& c : row) c *= prior.weak_weight;

  std::vector<Eigen::Vector3f> r0(n), r1(n);
  for (int s = 0; s < n; ++s) {
    r0[s] = LogReflectance(reflectances.r0[s], options.log_epsilon);
    r1[s] = LogReflectance(reflectances.r1[s], options.log_epsilon);
  }
  const double diagonal = std::hypot(segmentation.labels.width(), segmentation.labels.height());
  const float radius2 = static_cast<float>(std::pow(prior.reference_radius * diagonal, 2));
  // Reference candidates of each known segment: the known segments within the radius.
  std::vector<std::vector<int>> near(n);
  tbb::parallel_for(0, n, [&](int s) {
    if (!reflectances.known[s]) return;
    for (int t = 0; t < n; ++t)
      if (t != s && reflectances.known[t] && (stats[t].centroid_px - stats[s].centroid_px).squaredNorm() <= radius2)
        near[s].push_back(t);
  });

  std::vector<uint8_t> labels(n);
  for (int s = 0; s < n; ++s) labels[s] = proxy_shadow[s] >= 0.5f ? 0 : 1;
  ShadowLabelling out;
  int round = 0;
  for (; round < prior.rounds; ++round) {
    tbb::parallel_for(0, n, [&](int s) {
      const auto& thesis = graph.energy.unary[s];
      double u0 = prior.thesis_weight * thesis[0] + prior.prior_weight * (1.0 - proxy_shadow[s]);
      double u1 = prior.thesis_weight * thesis[1] + prior.prior_weight * proxy_shadow[s];
      if (!near[s].empty()) {
        std::vector<float> d0, d1;
        d0.reserve(near[s].size());
        d1.reserve(near[s].size());
        for (int t : near[s]) {
          const Eigen::Vector3f& rt = labels[t] ? r1[t] : r0[t];
          d0.push_back((r0[s] - rt).cwiseAbs().sum());
          d1.push_back((r1[s] - rt).cwiseAbs().sum());
        }
        const int k = std::min<int>(prior.reference_k, static_cast<int>(near[s].size()));
        const double h0 = SumOfSmallest(&d0, k) / k, h1 = SumOfSmallest(&d1, k) / k;
        if (prior.reference_cap > 0) {
          // Absolute: a hypothesis whose best references are all farther than the cap gets the
          // full cost; when neither matches (a material with no twin nearby) nothing is said.
          u0 += prior.reference_weight * std::min(h0, prior.reference_cap) / prior.reference_cap;
          u1 += prior.reference_weight * std::min(h1, prior.reference_cap) / prior.reference_cap;
        } else {
          const double e0 = h0 + h1 > 1e-12 ? h0 / (h0 + h1) : 0.5;
          u0 += prior.reference_weight * e0;
          u1 += prior.reference_weight * (1.0 - e0);
        }
      } else {
        u0 += prior.reference_weight * (prior.reference_cap > 0 ? 1.0 : 0.5);
        u1 += prior.reference_weight * (prior.reference_cap > 0 ? 1.0 : 0.5);
      }
      energy.unary[s] = {u0, u1};
    });
    const std::vector<uint8_t> next = MinimizeSubmodular(energy, &out.energy);
    const bool same = next == labels;
    labels = next;
    if (same) {
      ++round;
      break;
    }
  }

  out.k = graph.k;
  out.strong_edges = graph.strong_edges;
  out.weak_edges = graph.weak_edges;
  out.equal_edges = graph.equal_edges;
  out.labels.assign(n, 0);
  for (int s = 0; s < n; ++s) {
    out.labels[s] = static_cast<int8_t>(labels[s]);
    const UnaryDecision d = graph.decisions[s];
    if (d == UnaryDecision::kUnknown) ++out.unknown;
    if (d == UnaryDecision::kUnknown || d == UnaryDecision::kEqual) continue;
    ++out.unary_decided;
    ++((d == UnaryDecision::kShadow || d == UnaryDecision::kShadowLocal) ? out.unary_shadow : out.unary_light);
    if (d == UnaryDecision::kShadowLocal || d == UnaryDecision::kLightLocal) ++out.unary_local;
  }
  const ImageI& pixels = segmentation.labels;
  out.pixel_labels.Resize(pixels.width(), pixels.height(), 1, 0.5f);
  int changed = 0;
  for (int s = 0; s < n; ++s) changed += (proxy_shadow[s] >= 0.5f ? 0 : 1) != labels[s];
  for (size_t i = 0; i < pixels.pixel_count(); ++i) {
    const int s = pixels.data()[i];
    if (s >= 0) out.pixel_labels.data()[i] = static_cast<float>(out.labels[s]);
  }
  out.message = Format(n, " segments labelled with the proxy prior in ", round, " round(s); ", changed,
                       " differ from the proxy's majority; thesis unary decided ", out.unary_decided, " (",
                       out.unary_shadow, " shadow); ", out.unknown, " without samples; energy ", out.energy);
  return out;
}

}  // namespace sunshift
