#include "intrinsic/multiview_vote.h"

#include <algorithm>
#include <cmath>

#include <tbb/parallel_for.h>

#include "core/error.h"

namespace sunshift {
namespace {

bool Labelled(float label) { return std::abs(label - 0.5f) > 0.25f; }  // 0 or 1, not 0.5

// A voter's sample at COLMAP pixel coordinates (u, v) (pixel x's centre at x + 0.5) of a point at
// camera depth z: the bilinear label and radiance over the four surrounding pixels, all of which
// must be valid, proxy-covered and labelled, and whose bilinear proxy depth must be z within the
// relative slack (the z-buffer test: an occluded point lies behind the surface B sees; four pixels
// straddling a depth edge interpolate to neither side); false otherwise.
// `final_v`: the values are final visibilities (any finite v in [0, 1] votes) instead of labels.
bool SampleVoter(const MultiViewVoteView& b, double u, double v, double z, double slack, bool final_v, double* label,
                 Eigen::Vector3d* rgb) {
  const int w = b.labels->width(), h = b.labels->height();
  const double x = u - 0.5, y = v - 0.5;
  if (!(x >= 0.0 && y >= 0.0 && x < w - 1 && y < h - 1)) return false;  // before the cast; rejects NaN
  const int x0 = static_cast<int>(x), y0 = static_cast<int>(y);
  const double fx = x - x0, fy = y - y0;
  const double weight[4] = {(1 - fx) * (1 - fy), fx * (1 - fy), (1 - fx) * fy, fx * fy};
  const int xs[4] = {x0, x0 + 1, x0, x0 + 1}, ys[4] = {y0, y0, y0 + 1, y0 + 1};
  *label = 0.0;
  rgb->setZero();
  double depth = 0.0;
  for (int k = 0; k < 4; ++k) depth += weight[k] * b.maps->depth_m.at(xs[k], ys[k]);
  if (!(std::abs(z - depth) <= slack * z)) return false;
  for (int k = 0; k < 4; ++k) {
    const float l = b.labels->at(xs[k], ys[k]);
    const bool usable = final_v ? (l >= 0.0f && l <= 1.0f) : Labelled(l);  // false for NaN
    if (!b.valid->at(xs[k], ys[k]) || b.maps->triangle_id.at(xs[k], ys[k]) < 0 || !usable) return false;
    *label += weight[k] * l;
    for (int c = 0; c < 3; ++c) (*rgb)[c] += weight[k] * b.rgb->at(xs[k], ys[k], c);
  }
  return rgb->allFinite();
}

void CheckView(const MultiViewVoteView& v, size_t index) {
  if (!v.camera || !v.rgb || !v.valid || !v.maps || !v.labels)
    throw Error(Format("VoteLabelsAcrossViews: view ", index, " lacks an input"));
  if (v.labels->empty()) return;
  const int w = v.camera->width(), h = v.camera->height();
  const auto same = [&](int iw, int ih) { return iw == w && ih == h; };
  if (!same(v.rgb->width(), v.rgb->height()) || v.rgb->channels() != 3 || !same(v.valid->width(), v.valid->height()) ||
      !same(v.maps->triangle_id.width(), v.maps->triangle_id.height()) ||
      !same(v.maps->barycentric.width(), v.maps->barycentric.height()) ||
      !same(v.maps->depth_m.width(), v.maps->depth_m.height()) ||
      !same(v.labels->width(), v.labels->height()) || v.labels->channels() != 1)
    throw Error(Format("VoteLabelsAcrossViews: view ", index, ": image, mask, proxy maps and labels must all be ", w,
                       "x", h, " (labels 1 channel, image 3)"));
}


// The photo-consistent votes on view a's proxy-covered, valid pixels: their indices, the sum of the
// voters' values (labels, or final v) and the voter count per pixel; the consistent (pixel, voter)
// pairs are counted in *pairs.
struct Votes {
  std::vector<int> pixel;
  std::vector<double> sum;
  std::vector<int> voters;
  int pairs = 0;
};

Votes GatherVotes(const Mesh& proxy, const std::vector<MultiViewVoteView>& views, size_t a, bool final_v,
                  const MultiViewVoteOptions& options) {
  const float eps = options.log_epsilon;
  const auto log_rgb = [eps](const Eigen::Vector3d& rgb) {
    Eigen::Vector3d out;
    for (int c = 0; c < 3; ++c) out[c] = std::log(std::max(0.0, rgb[c]) + eps);
    return out;
  };
  const MultiViewVoteView& va = views[a];
  const int w = va.camera->width(), h = va.camera->height();
  Votes votes;
  // The pixels to vote on and their proxy points X.
  std::vector<Eigen::Vector3d> point, front;
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const int tri = va.maps->triangle_id.at(x, y);
      if (tri < 0 || !va.valid->at(x, y)) continue;
      if (static_cast<size_t>(tri) >= proxy.triangle_count())
        throw Error(Format("VoteLabelsAcrossViews: view ", a, " names triangle ", tri, " of a ",
                           proxy.triangle_count(), "-triangle proxy"));
      Eigen::Vector3d X = Eigen::Vector3d::Zero();
      for (int k = 0; k < 3; ++k)
        X += static_cast<double>(va.maps->barycentric.at(x, y, k)) *
             proxy.vertices.row(proxy.triangles(tri, k)).transpose().cast<double>();
      const Eigen::Vector3d rgb(va.rgb->at(x, y, 0), va.rgb->at(x, y, 1), va.rgb->at(x, y, 2));
      if (!X.allFinite() || !rgb.allFinite()) continue;
      // The side of the triangle A sees: a voter must see the same side (a thin proxy wall's two
      // faces are two real surfaces).
      const Eigen::Vector3d v0 = proxy.vertices.row(proxy.triangles(tri, 0)).transpose().cast<double>();
      const Eigen::Vector3d n = (proxy.vertices.row(proxy.triangles(tri, 1)).transpose().cast<double>() - v0)
                                    .cross(proxy.vertices.row(proxy.triangles(tri, 2)).transpose().cast<double>() - v0);
      const Eigen::Vector3d facing = (X - va.camera->center_world()).dot(n) < 0.0 ? n : Eigen::Vector3d(-n);
      votes.pixel.push_back(y * w + x);
      point.push_back(X);
      front.push_back(facing);  // points towards A's side
    }
  const size_t n = votes.pixel.size();
  votes.sum.assign(n, 0.0);
  votes.voters.assign(n, 0);
  for (size_t b = 0; b < views.size(); ++b) {
    const MultiViewVoteView& vb = views[b];
    if (b == a || vb.labels->empty()) continue;
    const Eigen::Vector3d centre = vb.camera->center_world();
    const Eigen::Matrix3d rotation = vb.camera->camera_from_world_rotation();
    const Eigen::Vector3d translation = vb.camera->camera_from_world_translation();
    for (size_t i = 0; i < n; ++i) {
      if (front[i].dot(centre - point[i]) <= 0.0) continue;  // B is behind the surface A sees
      const auto p = vb.camera->ImageFromWorld(point[i]);
      if (!p) continue;
      const double z = (rotation * point[i] + translation).z();
      double label;
      Eigen::Vector3d rgb_b;
      if (!SampleVoter(vb, (*p)[0], (*p)[1], z, options.depth_slack, final_v, &label, &rgb_b)) continue;
      const int x = votes.pixel[i] % w, y = votes.pixel[i] / w;
      const Eigen::Vector3d rgb_a(va.rgb->at(x, y, 0), va.rgb->at(x, y, 1), va.rgb->at(x, y, 2));
      if ((log_rgb(rgb_a) - log_rgb(rgb_b)).cwiseAbs().maxCoeff() > options.photo_tolerance) continue;
      votes.sum[i] += label;
      ++votes.voters[i];
      ++votes.pairs;
    }
  }
  return votes;
}

void CheckOptions(const char* who, const MultiViewVoteOptions& options) {
  if (!(options.photo_tolerance >= 0.0) || !(options.margin >= 0.0 && options.margin < 0.5) ||
      !(options.depth_slack > 0.0 && options.depth_slack < 1.0) || !(options.log_epsilon > 0.0f))
    throw Error(Format(who, ": photo_tolerance >= 0, margin in [0, 0.5), depth_slack in (0, 1) and "
                       "log_epsilon > 0 are required"));
}

// The scaffolding both votes share: checks, one GatherVotes per view in parallel (each view writes
// only its own result and reads the inputs, so the output does not depend on scheduling), then the
// totals. decide(votes, i, &value, &out) applies the vote at the i-th gathered pixel.
template <typename Decide>
MultiViewVoteResult VoteAcrossViews(const char* who, const Mesh& proxy, const std::vector<MultiViewVoteView>& views,
                                    bool final_v, const MultiViewVoteOptions& options, const char* change,
                                    Decide decide) {
  if (proxy.triangle_count() == 0) throw Error(Format(who, ": the proxy has no triangles"));
  CheckOptions(who, options);
  for (size_t k = 0; k < views.size(); ++k) CheckView(views[k], k);

  MultiViewVoteResult result;
  result.views.resize(views.size());
  tbb::parallel_for(size_t{0}, views.size(), [&](size_t a) {
    const MultiViewVoteView& va = views[a];
    MultiViewVoteViewResult& out = result.views[a];
    if (va.labels->empty()) return;
    out.labels = *va.labels;
    const Votes votes = GatherVotes(proxy, views, a, final_v, options);
    out.consistent_voters = votes.pairs;
    for (size_t i = 0; i < votes.pixel.size(); ++i) {
      if (votes.voters[i] < std::max(1, options.min_voters)) continue;
      decide(votes, i, &out.labels.values()[static_cast<size_t>(votes.pixel[i])], &out);
    }
  });
  int total_voted = 0, total_changed = 0;
  for (const MultiViewVoteViewResult& out : result.views) {
    total_voted += out.voted;
    total_changed += out.to_shadow + out.to_light;
  }
  result.message = Format(final_v ? "final-v vote: " : "multi-view vote: ", total_voted,
                          " pixels with a confident photo-consistent vote, ", total_changed, change);
  return result;
}

}  // namespace

MultiViewVoteResult VoteLabelsAcrossViews(const Mesh& proxy, const std::vector<MultiViewVoteView>& views,
                                          const MultiViewVoteOptions& options) {
  return VoteAcrossViews(
      "VoteLabelsAcrossViews", proxy, views, false, options, " changed",
      [&](const Votes& votes, size_t i, float* label, MultiViewVoteViewResult* out) {
        // The pixel's own label is one more voter: two views that disagree keep their labels (no
        // swap), and a pixel changes only where most of the views that see it disagree with it.
        const bool own = Labelled(*label);
        const double mean = (votes.sum[i] + (own ? *label : 0.0)) / (votes.voters[i] + (own ? 1 : 0));
        if (std::abs(mean - 0.5) <= options.margin) return;
        ++out->voted;
        const float verdict = mean < 0.5 ? 0.0f : 1.0f;
        if (*label == verdict) return;
        (verdict == 0.0f ? out->to_shadow : out->to_light) += 1;
        *label = verdict;
      });
}

MultiViewVoteResult VoteFinalVisibilityAcrossViews(const Mesh& proxy, const std::vector<MultiViewVoteView>& views,
                                                   const MultiViewVoteOptions& options) {
  return VoteAcrossViews(
      "VoteFinalVisibilityAcrossViews", proxy, views, true, options, " moved across v = 0.5",
      [&](const Votes& votes, size_t i, float* v, MultiViewVoteViewResult* out) {
        if (!(*v >= 0.0f && *v <= 1.0f)) return;  // no usable own v (NaN): left alone
        // The pixel's own v is one more voter; it moves only where the mean is confidently on the
        // other side of ½, and then to that mean (a soft value: a penumbra's vote stays soft).
        const double mean = (votes.sum[i] + *v) / (votes.voters[i] + 1);
        if (std::abs(mean - 0.5) <= options.margin) return;
        ++out->voted;
        const bool shadow = mean < 0.5;
        if (shadow == (*v < 0.5f)) return;
        (shadow ? out->to_shadow : out->to_light) += 1;
        *v = options.move_to_mean ? static_cast<float>(mean) : (shadow ? 0.49f : 0.51f);
      });
}

std::vector<Image> OtherViewsShadowEvidence(const Mesh& proxy, const std::vector<MultiViewVoteView>& views,
                                            const MultiViewVoteOptions& options) {
  if (proxy.triangle_count() == 0) throw Error("OtherViewsShadowEvidence: the proxy has no triangles");
  CheckOptions("OtherViewsShadowEvidence", options);
  for (size_t k = 0; k < views.size(); ++k) CheckView(views[k], k);
  std::vector<Image> evidence(views.size());
  tbb::parallel_for(size_t{0}, views.size(), [&](size_t a) {
    if (views[a].labels->empty()) return;
    Image& out = evidence[a];
    out.Resize(views[a].labels->width(), views[a].labels->height(), 1, -1.0f);
    const Votes votes = GatherVotes(proxy, views, a, true, options);
    for (size_t i = 0; i < votes.pixel.size(); ++i)
      if (votes.voters[i] >= std::max(1, options.min_voters))
        out.values()[static_cast<size_t>(votes.pixel[i])] = static_cast<float>(1.0 - votes.sum[i] / votes.voters[i]);
  });
  return evidence;
}

int ApplyVotedVisibility(const Image& rgb, const Image& voted, IntrinsicLayers* layers) {
  SUNSHIFT_CHECK(layers != nullptr);
  IntrinsicLayers& l = *layers;
  if (rgb.channels() != 3 || !voted.SameSize(rgb) || voted.channels() != 1 || !l.visibility.SameSize(rgb) ||
      !l.shadow_label.SameSize(rgb) || !l.sun_shading.SameSize(rgb) || !l.sky_shading.SameSize(rgb) ||
      !l.indirect_shading.SameSize(rgb) || !l.reflectance.SameSize(rgb))
    throw InternalError("ApplyVotedVisibility: photo, voted v and layers must share one size");
  int changed = 0;
  for (size_t p = 0; p < rgb.pixel_count(); ++p) {
    const float v = voted.values()[p];
    if (v == l.visibility.values()[p] || !(v >= 0.0f && v <= 1.0f)) continue;
    ++changed;
    l.visibility.values()[p] = v;
    l.shadow_label.values()[p] = v < 0.5f ? 0.0f : 1.0f;
    for (int c = 0; c < 3; ++c) {
      // R = I / S_tot as DivideReflectance: guarded, clamped.
      const size_t i = p * 3 + c;
      const float total = v * l.sun_shading.values()[i] + l.sky_shading.values()[i] + l.indirect_shading.values()[i];
      const float r = total > 1e-6f ? rgb.values()[i] / total : 0.0f;
      l.reflectance.values()[i] = std::isfinite(r) ? std::clamp(r, 0.0f, kMaxReflectance) : 0.0f;
    }
  }
  return changed;
}

Image OracleShadowEvidence(const Image& gt_visibility, const Image& reach, bool only_reach) {
  if (reach.empty()) return Image();
  if (!gt_visibility.SameSize(reach) || gt_visibility.channels() != 1 || reach.channels() != 1)
    throw InternalError("OracleShadowEvidence: GT visibility and evidence differ in size");
  Image out(reach.width(), reach.height(), 1, -1.0f);
  for (size_t p = 0; p < out.pixel_count(); ++p) {
    const float v = gt_visibility.values()[p];
    if ((!only_reach || reach.values()[p] >= 0.0f) && std::isfinite(v)) out.values()[p] = 1.0f - std::clamp(v, 0.0f, 1.0f);
  }
  return out;
}

}  // namespace sunshift
