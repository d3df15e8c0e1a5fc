// Measures the camera-ray (silhouette) free-space evidence (geometry/silhouette_evidence.h) against
// the truth (docs/labelling.md "Session 9: camera-ray (silhouette) evidence"):
//
//   build/bin/silhouette_bench SCENE (--truth L0.ply | --segments OUT.ply) [--proxy P.ply] [--parts DIR]
//       [--json OUT.json] [--match 0.10] [--mismatch 0.80] [--min-b-views 2] [--min-e-views 2]
//       [--pixel-step 1] [--no-sky-behind] [--sweep] [--dump CANDIDATES.csv]
//
// SCENE's photos and cameras with the proxy P (default: SCENE's own) give the segments; the truth is
// L0.ply, the near-exact level-0 proxy (bench/degradation.py's make_proxy, or make_scene.py
// --only-proxy --degradation 0), ray-cast along every candidate's pixel ray: its first hit t0.
//  - A candidate (a ray e -> x -> b through P, b the sky where nothing lies behind) truly sees through
//    when nothing true lies before the segment's end: t0 >= t_end (b - margin, or x + 0.5 m before the
//    sky). A segment is correct exactly then. Precision = correct / emitted, weighted precision = sum
//    of the correct weights / sum of all weights, recall = emitted true see-through / true
//    see-through candidates. "Harmful": a false segment whose true material [t0, t1] (t1 the truth's
//    next surface) overlaps the proxy's material [e, x]: a carving would remove true geometry there
//    (a false segment through geometry the proxy lacks, a dropped pole, carves nothing).
//  - Also counted over ALL pixels: P's first hit t_p finite and t0 > t_p + 5 cm ("sees deeper than
//    e"), and t0 = inf ("sees sky through P").
// --parts DIR (bench/silhouette_parts_blender.py's output) splits the figures by the part the ray
// enters at e: "crown" when e lies within its crown sphere's radius + 0.25 m (crowns.json), else the
// class of the level-0 object nearest e (class_<name>.ply, distance probed by 26 rays, <= 0.6 m), else
// "other".
// --segments writes the segments (WriteFreeSegmentsPly); without --truth that is all it does (a
// scene without ground truth: the segments for the carving); --sweep re-scores the kept candidates at
// other thresholds (no re-tracing). Reports, never asserts.
#include <tbb/parallel_for.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "core/error.h"
#include "geometry/raytracer.h"
#include "geometry/silhouette_evidence.h"
#include "io/mesh_io.h"
#include "io/scene.h"

namespace fs = std::filesystem;
using namespace sunshift;

namespace {

struct Part {
  std::string name;
  std::unique_ptr<RayTracer> tracer;
};

struct Crown {
  Eigen::Vector3d centre;
  double radius;
};

double FirstHit(const RayTracer& tracer, const std::vector<Eigen::Vector3d>& o, const std::vector<Eigen::Vector3d>& d,
                std::vector<double>* t) {
  RayBatch batch;
  batch.origins.resize(static_cast<Eigen::Index>(o.size()), 3);
  batch.directions.resize(static_cast<Eigen::Index>(o.size()), 3);
  for (size_t k = 0; k < o.size(); ++k) {
    batch.origins.row(static_cast<Eigen::Index>(k)) = o[k].cast<float>().transpose();
    batch.directions.row(static_cast<Eigen::Index>(k)) = d[k].cast<float>().transpose();
  }
  const HitBatch hits = tracer.Intersect(batch);
  t->resize(o.size());
  for (size_t k = 0; k < o.size(); ++k) (*t)[k] = hits.triangle[k] >= 0 ? hits.t[k] : INFINITY;
  return 0;
}

// Approximate distance from p to a mesh: the nearest hit of 26 rays (cube directions), capped.
double ProbeDistance(const RayTracer& tracer, const Eigen::Vector3d& p, double cap) {
  std::vector<Eigen::Vector3d> o, d;
  for (int a = -1; a <= 1; ++a)
    for (int b = -1; b <= 1; ++b)
      for (int c = -1; c <= 1; ++c)
        if (a || b || c) {
          o.push_back(p);
          d.push_back(Eigen::Vector3d(a, b, c).normalized());
        }
  std::vector<double> t;
  FirstHit(tracer, o, d, &t);
  double best = cap;
  for (const double x : t) best = std::min(best, x);
  return best;
}


// Inside a closed (possibly overlapping) mesh: walking from p to infinity along a fixed, slightly
// tilted direction, (back faces crossed) - (front faces crossed) > 0. Up to 64 surfaces per walk.
std::vector<uint8_t> Inside(const RayTracer& tracer, const std::vector<Eigen::Vector3d>& points) {
  const Eigen::Vector3d dir = Eigen::Vector3d(0.0131, 0.0217, 1.0).normalized();
  std::vector<int> depth(points.size(), 0);
  std::vector<double> t(points.size(), 0.0);
  std::vector<size_t> active(points.size());
  for (size_t k = 0; k < points.size(); ++k) active[k] = k;
  const Points3f& normals = tracer.triangle_normals();
  for (int pass = 0; pass < 64 && !active.empty(); ++pass) {
    RayBatch batch;
    batch.origins.resize(static_cast<Eigen::Index>(active.size()), 3);
    batch.directions.resize(static_cast<Eigen::Index>(active.size()), 3);
    for (size_t a = 0; a < active.size(); ++a) {
      batch.origins.row(static_cast<Eigen::Index>(a)) = (points[active[a]] + t[active[a]] * dir).cast<float>().transpose();
      batch.directions.row(static_cast<Eigen::Index>(a)) = dir.cast<float>().transpose();
    }
    const HitBatch hits = tracer.Intersect(batch);
    std::vector<size_t> next;
    for (size_t a = 0; a < active.size(); ++a) {
      if (hits.triangle[a] < 0) continue;
      const size_t k = active[a];
      t[k] += hits.t[a] + 1e-4;
      const double f = normals.row(hits.triangle[a]).cast<double>().dot(dir);
      depth[k] += f > 0 ? 1 : f < 0 ? -1 : 0;
      next.push_back(k);
    }
    active.swap(next);
  }
  std::vector<uint8_t> out(points.size());
  for (size_t k = 0; k < points.size(); ++k) out[k] = depth[k] > 0;
  return out;
}

struct Tally {
  size_t truth = 0, candidates = 0, emitted = 0, correct = 0, recalled = 0, harmful = 0;
  double weight = 0, weight_correct = 0;
};

nlohmann::json TallyJson(const Tally& t) {
  return {{"true_see_through", t.truth}, {"candidates", t.candidates}, {"emitted", t.emitted},
          {"correct", t.correct}, {"precision", t.emitted ? double(t.correct) / t.emitted : NAN},
          {"weighted_precision", t.weight > 0 ? t.weight_correct / t.weight : NAN},
          {"recall", t.truth ? double(t.recalled) / t.truth : NAN}, {"weight", t.weight}, {"harmful", t.harmful}};
}

void PrintTally(const std::string& name, const Tally& t) {
  std::printf("  %-10s true see-through %6zu of %6zu candidates | emitted %5zu, correct %5zu: precision %.3f, "
              "weighted %.3f, recall %.3f; harmful %zu\n",
              name.c_str(), t.truth, t.candidates, t.emitted, t.correct, t.emitted ? double(t.correct) / t.emitted : NAN,
              t.weight > 0 ? t.weight_correct / t.weight : NAN, t.truth ? double(t.recalled) / t.truth : NAN, t.harmful);
}

}  // namespace

int main(int argc, char** argv) {
  try {
    std::string dump_path, scene_dir, proxy_path, truth_path, parts_dir, segments_path, json_path;
    SilhouetteEvidenceOptions options;
    bool sweep = false;
    for (int a = 1; a < argc; ++a) {
      const std::string arg = argv[a];
      auto value = [&]() -> std::string {
        if (a + 1 >= argc) throw Error(Format(arg, " needs a value"));
        return argv[++a];
      };
      if (arg == "--proxy") proxy_path = value();
      else if (arg == "--truth") truth_path = value();
      else if (arg == "--parts") parts_dir = value();
      else if (arg == "--segments") segments_path = value();
      else if (arg == "--json") json_path = value();
      else if (arg == "--match") options.match_tolerance = std::stod(value());
      else if (arg == "--mismatch") options.mismatch_min = std::stod(value());
      else if (arg == "--min-b-views") options.min_b_views = std::stoi(value());
      else if (arg == "--min-e-views") options.min_e_views = std::stoi(value());
      else if (arg == "--min-thickness") options.min_thickness_m = std::stod(value());
      else if (arg == "--pixel-step") options.pixel_step = std::stoi(value());
      else if (arg == "--sweep") sweep = true;
      else if (arg == "--no-sky-behind") options.sky_behind = false;
      else if (arg == "--dump") dump_path = value();
      else if (arg.rfind("--", 0) == 0) throw Error(Format("unknown option ", arg));
      else scene_dir = arg;
    }
    if (scene_dir.empty() || (truth_path.empty() && segments_path.empty()))
      throw Error("usage: silhouette_bench SCENE (--truth L0.ply | --segments OUT.ply) [--proxy P.ply] [--parts DIR] "
                  "[--segments OUT.ply] [--json OUT.json] [--match X] [--mismatch X] [--min-b-views N] "
                  "[--min-e-views N] [--no-sky-behind] [--sweep] [--dump FILE.csv]");
    Scene scene = LoadScene(scene_dir);
    if (!proxy_path.empty()) scene.proxy = ReadMesh(proxy_path);
    ValidateMesh(scene.proxy, proxy_path.empty() ? scene.proxy_path : proxy_path);
    const RayTracer proxy(scene.proxy, "proxy");
    if (truth_path.empty()) {  // no truth: the segments alone, for the carving
      SilhouetteReport report;
      const FreeSegments segments = SilhouetteFreeSegments(scene.views, proxy, options, &report);
      std::printf("%s\n", report.Summary().c_str());
      WriteFreeSegmentsPly(segments_path, segments);
      std::printf("wrote %zu segments to %s\n", segments.size(), segments_path.c_str());
      return 0;
    }
    const Mesh truth_mesh = ReadMesh(truth_path);
    const RayTracer truth(truth_mesh, truth_path);
    std::vector<Crown> crowns;
    std::vector<Part> parts;
    if (!parts_dir.empty()) {
      std::ifstream in(fs::path(parts_dir) / "crowns.json");
      if (!in) throw Error(Format(parts_dir, "/crowns.json: cannot open"));
      const nlohmann::json doc = nlohmann::json::parse(in);
      for (const auto& c : doc.at("crowns"))
        crowns.push_back({Eigen::Vector3d(c.at("centre")[0], c.at("centre")[1], c.at("centre")[2]), c.at("radius")});
      for (const auto& entry : fs::directory_iterator(parts_dir)) {
        const std::string f = entry.path().filename().string();
        if (f.rfind("class_", 0) != 0 || entry.path().extension() != ".ply") continue;
        Part p;
        p.name = f.substr(6, f.size() - 10);
        p.tracer = std::make_unique<RayTracer>(ReadMesh(entry.path().string()), f);
        parts.push_back(std::move(p));
      }
    }
    options.keep_candidates = true;
    SilhouetteReport report;
    const FreeSegments segments = SilhouetteFreeSegments(scene.views, proxy, options, &report);
    std::printf("%s\n", report.Summary().c_str());

    // Truth along every candidate ray.
    const auto& cands = report.candidate_list;
    std::vector<Eigen::Vector3d> o, d;
    for (const auto& c : cands) {
      o.push_back(c.origin);
      d.push_back(c.direction);
    }
    std::vector<double> t0, t1;
    FirstHit(truth, o, d, &t0);
    {  // the truth's next surface after t0: [t0, t1] is true material when t0 enters a solid
      std::vector<Eigen::Vector3d> o2;
      for (size_t k = 0; k < o.size(); ++k) o2.push_back(o[k] + (std::isfinite(t0[k]) ? t0[k] + 1e-4 : 0.0) * d[k]);
      FirstHit(truth, o2, d, &t1);
      for (size_t k = 0; k < o.size(); ++k) t1[k] = std::isfinite(t0[k]) ? t0[k] + 1e-4 + t1[k] : INFINITY;
    }
    // Part of every candidate (by its entry point e).
    std::vector<std::string> part(cands.size(), "all");
    if (!parts_dir.empty())
      tbb::parallel_for(size_t(0), cands.size(), [&](size_t k) {
        const Eigen::Vector3d e = cands[k].origin + cands[k].t_entry * cands[k].direction;
        for (const Crown& c : crowns)
          if ((e - c.centre).norm() <= c.radius + 0.25) {
            part[k] = "crown";
            return;
          }
        double best = 0.6;
        std::string name = "other";
        for (const Part& p : parts) {
          if (p.name == "crown") continue;
          const double dist = ProbeDistance(*p.tracer, e, 0.6);
          if (dist < best) {
            best = dist;
            name = p.name;
          }
        }
        part[k] = name;
      });
    std::vector<uint8_t> is_true(cands.size()), harmful(cands.size());
    for (size_t k = 0; k < cands.size(); ++k) {
      is_true[k] = t0[k] >= cands[k].t_end;
      // Harmful: true material [t0, t1] overlaps the proxy's material [e, x] along the ray (a carving
      // on this segment would remove true geometry; a false segment through geometry the proxy lacks,
      // a dropped pole, carves nothing).
      harmful[k] = !is_true[k] && t0[k] < cands[k].t_exit && t1[k] > cands[k].t_entry;
    }

    std::map<std::string, Tally> tallies;
    for (size_t k = 0; k < cands.size(); ++k) {
      std::vector<std::string> keys = {"all"};
      if (part[k] != "all") keys.push_back(part[k]);
      for (const std::string& key : keys) {
        Tally& t = tallies[key];
        ++t.candidates;
        t.truth += is_true[k];
        if (!cands[k].emitted) continue;
        ++t.emitted;
        t.harmful += harmful[k];
        t.weight += cands[k].weight;
        if (is_true[k]) {
          ++t.correct;
          ++t.recalled;
          t.weight_correct += cands[k].weight;
        }
      }
    }
    // All pixels: deeper than the proxy's first hit, or sky through the proxy.
    size_t pixels = 0, deeper = 0, sky_through = 0;
    for (const View& view : scene.views) {
      std::vector<Eigen::Vector3d> po, pd;
      for (int y = 0; y < view.camera.height(); y += options.pixel_step)
        for (int x = 0; x < view.camera.width(); x += options.pixel_step) {
          const auto ray = view.camera.WorldRayFromImage({x + 0.5, y + 0.5});
          if (!ray) continue;
          po.push_back(view.camera.center_world());
          pd.push_back(ray->normalized());
        }
      std::vector<double> tp, tt;
      FirstHit(proxy, po, pd, &tp);
      FirstHit(truth, po, pd, &tt);
      for (size_t k = 0; k < tp.size(); ++k) {
        ++pixels;
        if (!std::isfinite(tp[k])) continue;
        if (!std::isfinite(tt[k])) ++sky_through;
        else if (tt[k] > tp[k] + 0.05) ++deeper;
      }
    }
    std::printf("all pixels %zu: %zu see deeper than the proxy's first hit (+5 cm), %zu see sky through it\n", pixels,
                deeper, sky_through);
    std::printf("candidates (e -> x -> b rays) by part of e; a segment is correct when the truth's first hit lies "
                "at or beyond its end:\n");
    for (const auto& [name, t] : tallies) PrintTally(name, t);
    nlohmann::json out = {{"scene", scene_dir}, {"proxy", proxy_path.empty() ? scene.proxy_path : proxy_path},
                          {"truth", truth_path}, {"summary", report.Summary()}, {"segments", segments.size()},
                          {"pixels", pixels}, {"deeper_than_proxy", deeper}, {"sky_through_proxy", sky_through},
                          {"options", {{"match_tolerance", options.match_tolerance}, {"mismatch_min", options.mismatch_min},
                                       {"min_b_views", options.min_b_views}, {"min_e_views", options.min_e_views}}}};
    for (const auto& [name, t] : tallies) out["parts"][name] = TallyJson(t);
    // Crown excess covered: 5-cm grid cells within each crown sphere (radius + 0.25 m) that lie inside
    // the proxy but outside the level-0 crown (the excess a carving should remove), and the share of
    // them a segment passes through; cells inside the level-0 geometry that a segment passes through
    // (what a carving on this evidence alone would wrongly remove).
    if (!crowns.empty()) {
      FreeSegments oracle;
      for (size_t k = 0; k < cands.size(); ++k)
        if (is_true[k]) {
          FreeSegment s;
          s.from = cands[k].origin;
          s.to = cands[k].origin + cands[k].t_end * cands[k].direction;
          oracle.push_back(s);
        }
      const Part* crown_part = nullptr;
      for (const Part& p : parts)
        if (p.name == "crown") crown_part = &p;
      if (!crown_part) throw Error(Format(parts_dir, ": no class_crown.ply"));
      const double cell = 0.05;
      for (size_t ci = 0; ci < crowns.size(); ++ci) {
        const Crown& c = crowns[ci];
        const double r = c.radius + 0.25;
        const int n = static_cast<int>(std::ceil(2 * r / cell));
        const Eigen::Vector3d lo = c.centre - Eigen::Vector3d::Constant(r);
        std::vector<Eigen::Vector3d> pts;
        std::vector<int> index(static_cast<size_t>(n) * n * n, -1);
        for (int i = 0; i < n; ++i)
          for (int j = 0; j < n; ++j)
            for (int k = 0; k < n; ++k) {
              const Eigen::Vector3d p = lo + cell * Eigen::Vector3d(i + 0.5, j + 0.5, k + 0.5);
              if ((p - c.centre).norm() > r) continue;
              index[(static_cast<size_t>(i) * n + j) * n + k] = static_cast<int>(pts.size());
              pts.push_back(p);
            }
        const std::vector<uint8_t> in_proxy = Inside(proxy, pts), in_crown = Inside(*crown_part->tracer, pts),
                                   in_truth = Inside(truth, pts);
        // Max segment weight per cell, for the emitted segments and for the oracle set (every truly
        // see-through candidate's segment: what perfect camera-ray evidence could cover).
        const auto rasterise = [&](const FreeSegments& set) {
          std::vector<float> hit(pts.size(), 0.0f);
          for (const FreeSegment& s : set) {
            // Clip the segment to the sphere, then step through it at a quarter cell.
            const Eigen::Vector3d seg = s.to - s.from;
            const double len = seg.norm();
            if (!(len > 0)) continue;
            const Eigen::Vector3d u = seg / len;
            const double b = u.dot(s.from - c.centre), q = (s.from - c.centre).squaredNorm() - r * r;
            const double disc = b * b - q;
            if (disc <= 0) continue;
            const double t_in = std::max(0.0, -b - std::sqrt(disc)), t_out = std::min(len, -b + std::sqrt(disc));
            for (double t = t_in; t <= t_out; t += 0.25 * cell) {
              const Eigen::Vector3d g = (s.from + t * u - lo) / cell;
              const int i = static_cast<int>(std::floor(g.x())), j = static_cast<int>(std::floor(g.y())),
                        k = static_cast<int>(std::floor(g.z()));
              if (i < 0 || j < 0 || k < 0 || i >= n || j >= n || k >= n) continue;
              const int id = index[(static_cast<size_t>(i) * n + j) * n + k];
              if (id >= 0) hit[id] = std::max(hit[id], s.weight);
            }
          }
          return hit;
        };
        const std::vector<float> hit = rasterise(segments), oracle_hit = rasterise(oracle);
        size_t oracle_covered = 0;
        for (size_t p = 0; p < pts.size(); ++p) oracle_covered += in_proxy[p] && !in_crown[p] && oracle_hit[p] > 0;
        size_t excess = 0, covered = 0, true_cells = 0, wrongly = 0, proxy_cells = 0;
        double covered_w = 0;
        for (size_t p = 0; p < pts.size(); ++p) {
          proxy_cells += in_proxy[p];
          if (in_proxy[p] && !in_crown[p]) {
            ++excess;
            covered += hit[p] > 0;
            covered_w += hit[p];
          }
          if (in_truth[p]) {
            ++true_cells;
            wrongly += hit[p] > 0;
          }
        }
        std::printf("crown %zu: %zu proxy cells, %zu excess (outside the level-0 crown, %.3f m^3), %zu covered by a "
                    "segment (%.3f; max-weight sum %.3f; all truly see-through candidates: %.3f), %zu of %zu true "
                    "cells crossed by a segment\n",
                    ci, proxy_cells, excess, excess * cell * cell * cell, covered,
                    excess ? double(covered) / excess : NAN, excess ? covered_w / excess : NAN,
                    excess ? double(oracle_covered) / excess : NAN, wrongly, true_cells);
        out["crown_excess"].push_back({{"proxy_cells", proxy_cells}, {"excess_cells", excess}, {"covered", covered},
                                       {"covered_share", excess ? double(covered) / excess : NAN},
                                       {"covered_weighted", excess ? covered_w / excess : NAN},
                                       {"oracle_covered_share", excess ? double(oracle_covered) / excess : NAN},
                                       {"true_cells", true_cells}, {"true_cells_crossed", wrongly}, {"cell_m", cell}});
      }
    }
    if (sweep) {
      std::printf("sweep (all parts): match mismatch min_b -> emitted precision weighted recall harmful\n");
      for (const double match : {0.08, 0.10, 0.15, 0.20, 0.30})
        for (const double mismatch : {0.3, 0.4, 0.6, 0.8, 1.0})
          for (const int min_b : {1, 2, 3}) {
            if (!(mismatch > match)) continue;
            Tally t;
            for (size_t k = 0; k < cands.size(); ++k) {
              const auto& c = cands[k];
              t.truth += is_true[k];
              if (c.n_b < (c.sky ? options.sky_min_views : min_b) ||
                  c.n_e < (c.sky ? options.sky_min_e_views : options.min_e_views) || !(c.d_b <= match))
                continue;
              const double de = c.n_e > 0 ? c.d_e : mismatch;
              if (!(de >= mismatch)) continue;
              const double w = std::clamp((de - c.d_b) / options.weight_scale, 0.0, 1.0) * std::min(1.0, c.n_b / 3.0);
              if (!(w > 0)) continue;
              ++t.emitted;
              t.harmful += harmful[k];
              t.weight += w;
              if (is_true[k]) {
                ++t.correct;
                ++t.recalled;
                t.weight_correct += w;
              }
            }
            std::printf("  %.2f %.2f %d -> %6zu %.3f %.3f %.3f %zu\n", match, mismatch, min_b, t.emitted,
                        t.emitted ? double(t.correct) / t.emitted : NAN, t.weight > 0 ? t.weight_correct / t.weight : NAN,
                        t.truth ? double(t.recalled) / t.truth : NAN, t.harmful);
            out["sweep"].push_back({{"match", match}, {"mismatch", mismatch}, {"min_b_views", min_b},
                                    {"tally", TallyJson(t)}});
          }
    }
    if (!dump_path.empty()) {  // one line per candidate, for analysis
      std::ofstream f(dump_path);
      f << "sky,view,x,y,part,t_entry,t_exit,t_behind,t_truth,t_truth_next,d_b,d_e,spread_b,spread_e,n_b,n_e,weight,emitted,true\n";
      for (size_t k = 0; k < cands.size(); ++k) {
        const auto& c = cands[k];
        f << int(c.sky) << "," << c.view << "," << c.x << "," << c.y << "," << part[k] << "," << c.t_entry << "," << c.t_exit << ","
          << c.t_behind << "," << t0[k] << "," << t1[k] << "," << c.d_b << "," << c.d_e << "," << c.spread_b << ","
          << c.spread_e << "," << c.n_b << "," << c.n_e << ","
          << c.weight << "," << c.emitted << "," << int(is_true[k]) << "\n";
      }
      if (!f) throw Error(Format(dump_path, ": write failed"));
    }
    if (!segments_path.empty()) {
      WriteFreeSegmentsPly(segments_path, segments);
      std::printf("wrote %zu segments to %s\n", segments.size(), segments_path.c_str());
    }
    if (!json_path.empty()) {
      std::ofstream f(json_path);
      f << out.dump(2) << "\n";
      if (!f) throw Error(Format(json_path, ": write failed"));
    }
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "silhouette_bench: %s\n", e.what());
    return 1;
  }
}
