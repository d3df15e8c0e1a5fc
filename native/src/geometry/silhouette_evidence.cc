#include "geometry/silhouette_evidence.h"

#include <tbb/parallel_for.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <limits>
#include <sstream>

#include "core/error.h"
#include "geometry/view_maps.h"
#include "io/atomic_file.h"

namespace sunshift {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kRetraceStep = 1e-4;  // m past a hit before tracing on (the BVH's self-hit margin)

void CheckOptions(const SilhouetteEvidenceOptions& o) {
  if (!(o.match_tolerance > 0) || !(o.mismatch_min > o.match_tolerance) || !(o.weight_scale > 0) ||
      o.min_b_views < 1 || o.sky_min_views < 1 || o.sky_min_e_views < 0 || !(o.sky_past_exit_m >= 0) || o.min_e_views < 0 || !(o.min_thickness_m >= 0) || !(o.end_margin_m >= 0) ||
      !(o.end_margin_rel >= 0 && o.end_margin_rel < 1) || !(o.depth_slack > 0 && o.depth_slack < 1) ||
      !(o.min_view_cosine >= 0 && o.min_view_cosine < 1) || !(o.log_epsilon > 0) || o.max_hits < 3 ||
      o.max_hits > 4096 || o.pixel_step < 1 || !std::isfinite(o.match_tolerance + o.mismatch_min + o.weight_scale +
                                                                  o.min_thickness_m + o.end_margin_m))
    throw Error(
        "silhouette evidence: options out of range (0 < match_tolerance < mismatch_min, weight_scale > 0, "
        "min_b_views >= 1, sky_min_views >= 1, sky_min_e_views >= 0, sky_past_exit_m >= 0, min_e_views >= 0, min_thickness_m >= 0, end_margin_m >= 0, 0 <= end_margin_rel < 1, "
        "0 < depth_slack < 1, 0 <= min_view_cosine < 1, log_epsilon > 0, 3 <= max_hits <= 4096, pixel_step >= 1, "
        "all finite)");
}

// Another view's radiance at world point X on a proxy triangle of unit normal n: X must face the
// camera (n . to_camera >= min_cosine), project inside it, and the four pixels around the projection
// must be valid, finite, proxy-covered, with the bilinear proxy depth within the relative slack of
// X's depth (the z-buffer test; four pixels straddling a depth edge interpolate to neither side).
bool SampleView(const View& view, const ViewMaps& maps, const Eigen::Vector3d& X, const Eigen::Vector3d& n,
                const SilhouetteEvidenceOptions& o, Eigen::Vector3d* rgb) {
  const Eigen::Vector3d to_camera = view.camera.center_world() - X;
  const double distance = to_camera.norm();
  if (!(distance > 0) || n.dot(to_camera) < o.min_view_cosine * distance) return false;
  const Eigen::Vector3d pc = view.camera.camera_from_world_rotation() * X + view.camera.camera_from_world_translation();
  const std::optional<Eigen::Vector2d> p = view.camera.ImageFromWorld(X);
  if (!p) return false;
  const int w = view.camera.width(), h = view.camera.height();
  const double x = (*p)[0] - 0.5, y = (*p)[1] - 0.5;
  if (!(x >= 0.0 && y >= 0.0 && x < w - 1 && y < h - 1)) return false;  // before the cast; rejects NaN
  const int x0 = static_cast<int>(x), y0 = static_cast<int>(y);
  const double fx = x - x0, fy = y - y0;
  const double weight[4] = {(1 - fx) * (1 - fy), fx * (1 - fy), (1 - fx) * fy, fx * fy};
  const int xs[4] = {x0, x0 + 1, x0, x0 + 1}, ys[4] = {y0, y0, y0 + 1, y0 + 1};
  double depth = 0.0;
  rgb->setZero();
  for (int k = 0; k < 4; ++k) {
    if (maps.triangle_id.at(xs[k], ys[k]) < 0) return false;
    if (!view.image.valid.empty() && !view.image.valid.at(xs[k], ys[k])) return false;
    depth += weight[k] * maps.depth_m.at(xs[k], ys[k]);
    for (int c = 0; c < 3; ++c) (*rgb)[c] += weight[k] * view.image.rgb.at(xs[k], ys[k], c);
  }
  if (!(std::abs(pc.z() - depth) <= o.depth_slack * pc.z())) return false;
  return rgb->allFinite();
}

// Another view's radiance of the sky in world direction d (a point at infinity: the same sky radiance
// from every camera): d must project inside the view and the four pixels around the projection must
// be valid, finite and missed by the proxy (the view sees sky there too).
bool SampleSky(const View& view, const ViewMaps& maps, const Eigen::Vector3d& d, Eigen::Vector3d* rgb) {
  const Eigen::Vector3d dc = view.camera.camera_from_world_rotation() * d;
  const std::optional<Eigen::Vector2d> p = view.camera.ImageFromCamera(dc);
  if (!p) return false;
  const int w = view.camera.width(), h = view.camera.height();
  const double x = (*p)[0] - 0.5, y = (*p)[1] - 0.5;
  if (!(x >= 0.0 && y >= 0.0 && x < w - 1 && y < h - 1)) return false;
  const int x0 = static_cast<int>(x), y0 = static_cast<int>(y);
  const double fx = x - x0, fy = y - y0;
  const double weight[4] = {(1 - fx) * (1 - fy), fx * (1 - fy), (1 - fx) * fy, fx * fy};
  const int xs[4] = {x0, x0 + 1, x0, x0 + 1}, ys[4] = {y0, y0, y0 + 1, y0 + 1};
  rgb->setZero();
  for (int k = 0; k < 4; ++k) {
    if (maps.triangle_id.at(xs[k], ys[k]) >= 0) return false;
    if (!view.image.valid.empty() && !view.image.valid.at(xs[k], ys[k])) return false;
    for (int c = 0; c < 3; ++c) (*rgb)[c] += weight[k] * view.image.rgb.at(xs[k], ys[k], c);
  }
  return rgb->allFinite();
}

double Median(std::vector<double>* values) {
  if (values->empty()) return -1.0;
  const size_t mid = values->size() / 2;
  std::nth_element(values->begin(), values->begin() + mid, values->end());
  double m = (*values)[mid];
  if (values->size() % 2 == 0) m = 0.5 * (m + *std::max_element(values->begin(), values->begin() + mid));
  return m;
}

// Where a pixel's ray stands in its walk through the proxy.
enum class Walk : uint8_t { kEntry, kInside, kBehind, kDone };
enum class Outcome : uint8_t { kNone, kMiss, kBackFirst, kOpen, kSky, kCandidate };

struct RayState {
  int x = 0, y = 0;
  Eigen::Vector3d direction = Eigen::Vector3d::Zero();
  double t = 0;  // distance reached along the ray
  Walk walk = Walk::kEntry;
  int nesting = 0, hits = 0;
  double t_entry = 0, t_exit = 0, t_behind = 0;
  int tri_entry = -1, tri_behind = -1;
  Outcome outcome = Outcome::kNone;
};

}  // namespace

double SilhouetteColourDistance(const Eigen::Vector3d& a, const Eigen::Vector3d& c, double eps) {
  if (!a.allFinite() || !c.allFinite()) return kInf;
  double d = 0;
  for (int k = 0; k < 3; ++k) d = std::max(d, std::abs(std::log(std::max(a[k], 0.0) + eps) - std::log(std::max(c[k], 0.0) + eps)));
  return d;
}

std::string SilhouetteReport::Summary() const {
  std::ostringstream s;
  s << "silhouette evidence: " << pixels << " pixels (" << invalid_pixels << " invalid), " << misses << " miss, "
    << back_first << " back face first, " << open_blob << " open blob, " << sky_behind << " sky behind, " << too_thin
    << " too thin; " << candidates << " candidates: " << few_views << " too few views, " << ambiguous
    << " ambiguous, " << emitted << " segments (weight " << weight_sum << "; sky behind: " << sky_candidates
    << " candidates, " << sky_emitted << " segments), " << seconds << " s";
  return s.str();
}

FreeSegments SilhouetteFreeSegments(const std::vector<View>& views, const RayTracer& proxy,
                                    const SilhouetteEvidenceOptions& options, SilhouetteReport* report) {
  const auto start = std::chrono::steady_clock::now();
  CheckOptions(options);
  if (views.empty()) throw Error("silhouette evidence: no views");
  for (const View& view : views)
    if (view.image.rgb.width() != view.camera.width() || view.image.rgb.height() != view.camera.height() ||
        view.image.rgb.channels() != 3 ||
        (!view.image.valid.empty() &&
         (view.image.valid.width() != view.camera.width() || view.image.valid.height() != view.camera.height())))
      throw Error(Format("silhouette evidence: ", view.name, ": the photo is not loaded or does not match its camera (",
                         view.camera.width(), "x", view.camera.height(), ")"));
  SilhouetteReport local;
  SilhouetteReport& rep = report ? *report : local;
  rep = SilhouetteReport();
  rep.emitted_per_view.assign(views.size(), 0);

  std::vector<ViewMaps> maps;
  maps.reserve(views.size());
  for (const View& view : views) maps.push_back(RenderViewMaps(proxy, view.camera));
  const Points3f& tri_normals = proxy.triangle_normals();

  FreeSegments segments;
  for (size_t i = 0; i < views.size(); ++i) {
    const View& view = views[i];
    const Eigen::Vector3d centre = view.camera.center_world();
    // 1. The rays of the valid pixels.
    std::vector<RayState> rays;
    for (int y = 0; y < view.camera.height(); y += options.pixel_step)
      for (int x = 0; x < view.camera.width(); x += options.pixel_step) {
        const float* c = view.image.rgb.pixel(x, y);
        if ((!view.image.valid.empty() && !view.image.valid.at(x, y)) || !std::isfinite(c[0]) || !std::isfinite(c[1]) ||
            !std::isfinite(c[2])) {
          ++rep.invalid_pixels;
          continue;
        }
        const std::optional<Eigen::Vector3d> d = view.camera.WorldRayFromImage({x + 0.5, y + 0.5});
        if (!d || !d->allFinite()) {
          ++rep.misses;
          continue;
        }
        RayState r;
        r.x = x;
        r.y = y;
        r.direction = d->normalized();
        rays.push_back(r);
      }
    rep.pixels += rays.size();
    // 2. Walk every ray through the proxy, one batch per surface: e (front), nesting back to 0 at
    //    x, then the next front face b.
    std::vector<size_t> active(rays.size());
    for (size_t k = 0; k < rays.size(); ++k) active[k] = k;
    for (int pass = 0; pass < options.max_hits && !active.empty(); ++pass) {
      RayBatch batch;
      batch.origins.resize(static_cast<Eigen::Index>(active.size()), 3);
      batch.directions.resize(static_cast<Eigen::Index>(active.size()), 3);
      for (size_t a = 0; a < active.size(); ++a) {
        const RayState& r = rays[active[a]];
        const Eigen::Vector3d o = centre + r.t * r.direction;
        batch.origins.row(static_cast<Eigen::Index>(a)) = o.cast<float>().transpose();
        batch.directions.row(static_cast<Eigen::Index>(a)) = r.direction.cast<float>().transpose();
      }
      const HitBatch hits = proxy.Intersect(batch);
      std::vector<size_t> next;
      for (size_t a = 0; a < active.size(); ++a) {
        RayState& r = rays[active[a]];
        const int tri = hits.triangle[a];
        const double th = hits.t[a];
        if (tri < 0 || !std::isfinite(th)) {
          r.outcome = r.walk == Walk::kEntry ? Outcome::kMiss : r.walk == Walk::kInside ? Outcome::kOpen : Outcome::kSky;
          r.walk = Walk::kDone;
          continue;
        }
        const double t_hit = r.t + th;
        r.t = t_hit + kRetraceStep;
        const Eigen::Vector3d n = tri_normals.row(tri).cast<double>().transpose();
        const double facing = n.dot(r.direction);
        if (facing == 0.0) {  // edge-on or degenerate triangle: trace on
          next.push_back(active[a]);
          continue;
        }
        const bool front = facing < 0.0;
        if (r.walk == Walk::kEntry) {
          if (!front) {
            r.outcome = Outcome::kBackFirst;
            r.walk = Walk::kDone;
            continue;
          }
          r.t_entry = t_hit;
          r.tri_entry = tri;
          r.nesting = 1;
          r.walk = Walk::kInside;
        } else if (r.walk == Walk::kInside) {
          r.nesting += front ? 1 : -1;
          if (r.nesting == 0) {
            r.t_exit = t_hit;
            r.walk = Walk::kBehind;
          }
        } else {  // kBehind
          r.outcome = front ? Outcome::kCandidate : Outcome::kOpen;  // a back face: a hole in b's front
          if (front) {
            r.t_behind = t_hit;
            r.tri_behind = tri;
          }
          r.walk = Walk::kDone;
          continue;
        }
        next.push_back(active[a]);
      }
      active.swap(next);
    }
    proxy.ThrowIfDeviceError();
    for (const size_t k : active) rays[k].outcome = Outcome::kOpen;  // max_hits reached: undecided
    // 3. The colour test on the e -> x -> b rays.
    std::vector<size_t> cand;
    for (size_t k = 0; k < rays.size(); ++k) {
      const RayState& r = rays[k];
      switch (r.outcome) {
        case Outcome::kMiss: ++rep.misses; break;
        case Outcome::kBackFirst: ++rep.back_first; break;
        case Outcome::kOpen: case Outcome::kNone: ++rep.open_blob; break;
        case Outcome::kSky:
          ++rep.sky_behind;
          if (options.sky_behind && r.t_exit - r.t_entry >= options.min_thickness_m) cand.push_back(k);
          break;
        case Outcome::kCandidate:
          if (r.t_behind - r.t_entry < options.min_thickness_m) ++rep.too_thin;
          else cand.push_back(k);
          break;
      }
    }
    std::vector<SilhouetteCandidate> tested(cand.size());
    tbb::parallel_for(size_t(0), cand.size(), [&](size_t c) {
      const RayState& r = rays[cand[c]];
      SilhouetteCandidate& out = tested[c];
      out.view = static_cast<int>(i);
      out.x = r.x;
      out.y = r.y;
      out.origin = centre;
      out.direction = r.direction;
      out.t_entry = r.t_entry;
      out.t_exit = r.t_exit;
      const bool sky = r.outcome == Outcome::kSky;
      out.sky = sky;
      out.t_behind = sky ? kInf : r.t_behind;
      out.t_end = sky ? r.t_exit + options.sky_past_exit_m
                      : std::max(0.0, r.t_behind - std::max(options.end_margin_m, options.end_margin_rel * r.t_behind));
      const float* px = view.image.rgb.pixel(r.x, r.y);
      const Eigen::Vector3d colour(px[0], px[1], px[2]);
      const Eigen::Vector3d e = centre + r.t_entry * r.direction, b = centre + (sky ? 0.0 : r.t_behind) * r.direction;
      const Eigen::Vector3d n_e = tri_normals.row(r.tri_entry).cast<double>().transpose();
      const Eigen::Vector3d n_b =
          sky ? Eigen::Vector3d::Zero() : Eigen::Vector3d(tri_normals.row(r.tri_behind).cast<double>().transpose());
      std::vector<double> db, de;
      std::vector<Eigen::Vector3d> cb, ce;
      for (size_t j = 0; j < views.size(); ++j) {
        if (j == i) continue;
        Eigen::Vector3d rgb;
        if (sky ? SampleSky(views[j], maps[j], r.direction, &rgb) : SampleView(views[j], maps[j], b, n_b, options, &rgb)) {
          db.push_back(SilhouetteColourDistance(colour, rgb, options.log_epsilon));
          cb.push_back(rgb);
        }
        if (SampleView(views[j], maps[j], e, n_e, options, &rgb)) {
          de.push_back(SilhouetteColourDistance(colour, rgb, options.log_epsilon));
          ce.push_back(rgb);
        }
      }
      const auto spread = [&](const std::vector<Eigen::Vector3d>& samples) {
        std::vector<double> pairs;
        for (size_t u = 0; u < samples.size(); ++u)
          for (size_t v = u + 1; v < samples.size(); ++v)
            pairs.push_back(SilhouetteColourDistance(samples[u], samples[v], options.log_epsilon));
        return static_cast<float>(Median(&pairs));
      };
      out.spread_b = spread(cb);
      out.spread_e = spread(ce);
      out.n_b = static_cast<int>(db.size());
      out.n_e = static_cast<int>(de.size());
      out.d_b = static_cast<float>(Median(&db));
      out.d_e = static_cast<float>(Median(&de));
      if (out.n_b < (sky ? options.sky_min_views : options.min_b_views) ||
          out.n_e < (sky ? options.sky_min_e_views : options.min_e_views))
        return;
      if (!(out.d_b <= options.match_tolerance)) return;
      // e seen by no other view (min_e_views 0): only b's match counts, at d_e = mismatch_min.
      const double d_e = out.n_e > 0 ? out.d_e : options.mismatch_min;
      if (!(d_e >= options.mismatch_min)) return;
      const double w = std::clamp((d_e - out.d_b) / options.weight_scale, 0.0, 1.0) * std::min(1.0, out.n_b / 3.0);
      if (!(w > 0)) return;
      out.weight = static_cast<float>(w);
      out.emitted = true;
    });
    for (const SilhouetteCandidate& c : tested) {
      ++rep.candidates;
      rep.sky_candidates += c.sky;
      rep.sky_emitted += c.sky && c.emitted;
      if (c.n_b < (c.sky ? options.sky_min_views : options.min_b_views) ||
          c.n_e < (c.sky ? options.sky_min_e_views : options.min_e_views))
        ++rep.few_views;
      else if (!c.emitted && c.d_b <= options.match_tolerance) ++rep.ambiguous;
      if (c.emitted) {
        FreeSegment s;
        s.from = c.origin;
        s.to = c.origin + c.t_end * c.direction;
        s.weight = c.weight;
        s.view = c.view;
        segments.push_back(s);
        ++rep.emitted;
        ++rep.emitted_per_view[i];
        rep.weight_sum += c.weight;
      }
      if (options.keep_candidates) rep.candidate_list.push_back(c);
    }
  }
  rep.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return segments;
}

void WriteFreeSegmentsPly(const std::string& path, const FreeSegments& segments) {
  for (const FreeSegment& s : segments)
    if (!s.from.allFinite() || !s.to.allFinite() || !std::isfinite(s.weight))
      throw Error(Format(path, ": a free segment has a non-finite endpoint or weight"));
  WriteAtomically(path, [&](const std::string& tmp) {
    std::ofstream out(tmp, std::ios::binary);
    if (!out) throw Error(Format(path, ": cannot open for writing"));
    out << "ply\nformat binary_little_endian 1.0\ncomment sunshift free segments (geometry/free_space.h): "
           "vertex 2k = from, 2k+1 = to of edge k\nelement vertex "
        << 2 * segments.size() << "\nproperty float x\nproperty float y\nproperty float z\nelement edge "
        << segments.size() << "\nproperty int vertex1\nproperty int vertex2\nproperty float weight\nproperty int view\n"
        << "end_header\n";
    for (const FreeSegment& s : segments)
      for (const Eigen::Vector3d& p : {s.from, s.to}) {
        const float xyz[3] = {static_cast<float>(p.x()), static_cast<float>(p.y()), static_cast<float>(p.z())};
        out.write(reinterpret_cast<const char*>(xyz), sizeof xyz);
      }
    for (size_t k = 0; k < segments.size(); ++k) {
      const int32_t v[2] = {static_cast<int32_t>(2 * k), static_cast<int32_t>(2 * k + 1)};
      out.write(reinterpret_cast<const char*>(v), sizeof v);
      out.write(reinterpret_cast<const char*>(&segments[k].weight), sizeof(float));
      const int32_t view = segments[k].view;
      out.write(reinterpret_cast<const char*>(&view), sizeof view);
    }
    if (!out) throw Error(Format(path, ": write failed"));
  });
}

FreeSegments ReadFreeSegmentsPly(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw Error(Format(path, ": cannot open"));
  std::string line;
  size_t vertices = 0, edges = 0;
  bool ended = false, binary = false;
  std::string properties;
  for (int n = 0; n < 64 && std::getline(in, line); ++n) {
    if (line == "end_header") {
      ended = true;
      break;
    }
    std::istringstream s(line);
    std::string word;
    s >> word;
    if (word == "format") binary = line == "format binary_little_endian 1.0";
    else if (word == "element") {
      std::string what;
      long long count = -1;
      s >> what >> count;
      if (count < 0 || count > (1LL << 31)) throw Error(Format(path, ": bad element count in '", line, "'"));
      (what == "vertex" ? vertices : what == "edge" ? edges : vertices) = static_cast<size_t>(count);
      if (what != "vertex" && what != "edge") throw Error(Format(path, ": unexpected element '", what, "'"));
    } else if (word == "property") properties += line + ";";
  }
  const std::string expected =
      "property float x;property float y;property float z;property int vertex1;property int vertex2;"
      "property float weight;property int view;";
  if (!ended || !binary || properties != expected || vertices != 2 * edges)
    throw Error(Format(path, ": not a free-segment PLY (WriteFreeSegmentsPly's binary layout)"));
  std::vector<float> xyz(3 * vertices);
  in.read(reinterpret_cast<char*>(xyz.data()), static_cast<std::streamsize>(xyz.size() * sizeof(float)));
  FreeSegments segments(edges);
  for (size_t k = 0; k < edges && in; ++k) {
    int32_t v[2], view;
    float weight;
    in.read(reinterpret_cast<char*>(v), sizeof v);
    in.read(reinterpret_cast<char*>(&weight), sizeof weight);
    in.read(reinterpret_cast<char*>(&view), sizeof view);
    if (!in) break;
    if (v[0] < 0 || v[1] < 0 || static_cast<size_t>(v[0]) >= vertices || static_cast<size_t>(v[1]) >= vertices)
      throw Error(Format(path, ": edge ", k, " names a vertex out of range"));
    segments[k].from = Eigen::Vector3d(xyz[3 * v[0]], xyz[3 * v[0] + 1], xyz[3 * v[0] + 2]);
    segments[k].to = Eigen::Vector3d(xyz[3 * v[1]], xyz[3 * v[1] + 1], xyz[3 * v[1] + 2]);
    segments[k].weight = weight;
    segments[k].view = view;
    if (!segments[k].from.allFinite() || !segments[k].to.allFinite() || !std::isfinite(weight))
      throw Error(Format(path, ": edge ", k, " has a non-finite endpoint or weight"));
  }
  if (!in) throw Error(Format(path, ": truncated (", edges, " segments announced)"));
  return segments;
}

}  // namespace sunshift
