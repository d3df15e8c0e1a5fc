#include "geometry/proxy_carve.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <optional>
#include <vector>

#include "core/error.h"
#include "geometry/normal_filter.h"

namespace sunshift {
namespace {

// The grid's geometry: origin (the padded box's minimum corner), spacing and size in voxels. Only
// the blocks of kBlock³ voxels a vertex's inward probe reaches hold counts (the courtyard's ground
// plane spans 50 m: a dense 4 cm grid over its bounds would be 250 M voxels).
constexpr int kBlock = 8;
struct GridGeometry {
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();
  double voxel = 0;
  Eigen::Vector3i size = Eigen::Vector3i::Zero();    // voxels, a multiple of kBlock
  Eigen::Vector3i blocks = Eigen::Vector3i::Zero();  // size / kBlock
  size_t block_count() const { return static_cast<size_t>(blocks.x()) * blocks.y() * blocks.z(); }
  Eigen::AlignedBox3d box() const { return {origin, origin + voxel * size.cast<double>()}; }
};

// Free and support weight of the allocated blocks; block_of[b] = -1 for a block no probe reaches.
struct SparseCounts {
  std::vector<int32_t> block_of;
  std::vector<float> free, held;  // kBlock³ per allocated block
  static size_t Local(const Eigen::Vector3i& cell) {
    return (static_cast<size_t>(cell.z() % kBlock) * kBlock + cell.y() % kBlock) * kBlock + cell.x() % kBlock;
  }
  size_t Block(const GridGeometry& g, const Eigen::Vector3i& cell) const {
    return (static_cast<size_t>(cell.z() / kBlock) * g.blocks.y() + cell.y() / kBlock) * g.blocks.x() + cell.x() / kBlock;
  }
  // The slot of `cell` in free / held, or -1 where its block is not allocated.
  int64_t Slot(const GridGeometry& g, const Eigen::Vector3i& cell) const {
    const int32_t b = block_of[Block(g, cell)];
    return b < 0 ? -1 : static_cast<int64_t>(b) * kBlock * kBlock * kBlock + static_cast<int64_t>(Local(cell));
  }
};

// Caps the dense block table (4 bytes a block) at 16 M entries: coarser voxels for a larger scene.
constexpr size_t kMaxBlockTable = size_t{1} << 24;

void CheckOptions(const CarveOptions& o) {
  if (!(o.voxel_m > 0) || !std::isfinite(o.voxel_m) || o.max_voxels < 1 || !(o.min_free > 0) ||
      !(o.support_ratio >= 0) || !std::isfinite(o.support_ratio) || !(o.max_offset_m > 0) ||
      !std::isfinite(o.max_offset_m))
    throw Error("proxy carving: options out of range (voxel_m > 0, max_voxels >= 1, min_free > 0, "
                "support_ratio >= 0, max_offset_m > 0)");
}

GridGeometry MakeGrid(const Mesh& mesh, const CarveOptions& options) {
  CheckOptions(options);
  ValidateMesh(mesh, "proxy carving");
  const Eigen::Vector3d lo = mesh.vertices.colwise().minCoeff().cast<double>().transpose();
  const Eigen::Vector3d hi = mesh.vertices.colwise().maxCoeff().cast<double>().transpose();
  GridGeometry g;
  g.voxel = options.voxel_m;
  for (int attempt = 0; attempt < 200; ++attempt) {
    const Eigen::Vector3d extent = hi - lo + Eigen::Vector3d::Constant(2.0 * kCarveGridPadding * g.voxel);
    for (int a = 0; a < 3; ++a) {
      g.blocks[a] = std::max(1, static_cast<int>(std::ceil(extent[a] / (g.voxel * kBlock))));
      g.size[a] = g.blocks[a] * kBlock;
    }
    if (g.block_count() <= kMaxBlockTable) break;
    g.voxel *= 1.1;
  }
  if (g.block_count() > kMaxBlockTable) throw Error("proxy carving: the proxy's bounds are too large for the grid");
  g.origin = lo - Eigen::Vector3d::Constant(kCarveGridPadding * g.voxel);
  return g;
}

// Clips the segment a + t (b − a), t in [0, 1], to the box; false when it misses it.
bool ClipToBox(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::AlignedBox3d& box, double* t0,
               double* t1) {
  double lo = 0, hi = 1;
  const Eigen::Vector3d d = b - a;
  for (int k = 0; k < 3; ++k) {
    if (std::abs(d[k]) < 1e-15) {
      if (a[k] < box.min()[k] || a[k] > box.max()[k]) return false;
      continue;
    }
    double ta = (box.min()[k] - a[k]) / d[k], tb = (box.max()[k] - a[k]) / d[k];
    if (ta > tb) std::swap(ta, tb);
    lo = std::max(lo, ta);
    hi = std::min(hi, tb);
    if (lo > hi) return false;
  }
  *t0 = lo;
  *t1 = hi;
  return true;
}

// Visits, in order, the cells of a grid of `size` cells that the segment start -> end (cell units,
// inside [0, size]) crosses (Amanatides & Woo), each cell clamped to [lo, hi].
template <typename Visit>
void Traverse(const Eigen::Vector3d& start, const Eigen::Vector3d& end, const Eigen::Vector3i& lo,
              const Eigen::Vector3i& hi, const Visit& visit) {
  Eigen::Vector3i cell, last, step;
  Eigen::Vector3d t_max, t_delta;
  for (int k = 0; k < 3; ++k) {
    cell[k] = std::clamp(static_cast<int>(std::floor(start[k])), lo[k], hi[k]);
    last[k] = std::clamp(static_cast<int>(std::floor(end[k])), lo[k], hi[k]);
    const double dk = end[k] - start[k];
    step[k] = dk > 0 ? 1 : (dk < 0 ? -1 : 0);
    if (step[k] == 0) {
      t_max[k] = t_delta[k] = std::numeric_limits<double>::infinity();
    } else {
      const double boundary = step[k] > 0 ? cell[k] + 1.0 : cell[k];
      t_max[k] = (boundary - start[k]) / dk;  // along start -> end, in [0, 1]
      t_delta[k] = 1.0 / std::abs(dk);
    }
  }
  // At most the cells a straight line can cross; the bound also guards against rounding loops.
  const int limit = std::abs(last.x() - cell.x()) + std::abs(last.y() - cell.y()) + std::abs(last.z() - cell.z()) + 3;
  for (int n = 0; n < limit; ++n) {
    visit(cell);
    if (cell == last) break;
    int axis = 0;
    if (t_max[1] < t_max[axis]) axis = 1;
    if (t_max[2] < t_max[axis]) axis = 2;
    if (!(t_max[axis] <= 1.0)) break;
    cell[axis] += step[axis];
    if (cell[axis] < lo[axis] || cell[axis] > hi[axis]) break;
    t_max[axis] += t_delta[axis];
  }
}

// Adds `weight` to every allocated voxel the segment crosses, once each: the blocks it crosses
// first, then the voxels inside the allocated ones.
void Rasterize(const GridGeometry& g, const FreeSegment& s, const SparseCounts& sparse, std::vector<float>* counts) {
  double t0 = 0, t1 = 0;
  if (!ClipToBox(s.from, s.to, g.box(), &t0, &t1)) return;
  const Eigen::Vector3d d = s.to - s.from;
  const Eigen::Vector3d start = (s.from + t0 * d - g.origin) / g.voxel;  // voxel units
  const Eigen::Vector3d end = (s.from + t1 * d - g.origin) / g.voxel;
  const Eigen::Vector3i zero = Eigen::Vector3i::Zero();
  Traverse(start / kBlock, end / kBlock, zero, g.blocks - Eigen::Vector3i::Ones(), [&](const Eigen::Vector3i& block) {
    const size_t b = (static_cast<size_t>(block.z()) * g.blocks.y() + block.y()) * g.blocks.x() + block.x();
    const int32_t slot = sparse.block_of[b];
    if (slot < 0) return;
    const Eigen::Vector3i lo = block * kBlock, hi = lo + Eigen::Vector3i::Constant(kBlock - 1);
    double u0 = 0, u1 = 0;
    const Eigen::AlignedBox3d box(lo.cast<double>(), (hi + Eigen::Vector3i::Ones()).cast<double>());
    if (!ClipToBox(start, end, box, &u0, &u1)) return;
    const Eigen::Vector3d e = end - start;
    float* base = counts->data() + static_cast<size_t>(slot) * kBlock * kBlock * kBlock;
    Traverse(start + u0 * e, start + u1 * e, lo, hi,
             [&](const Eigen::Vector3i& cell) { base[SparseCounts::Local(cell)] += s.weight; });
  });
}

bool UsableSegment(const FreeSegment& s) {
  return s.from.allFinite() && s.to.allFinite() && std::isfinite(s.weight) && s.weight > 0.0f;
}

}  // namespace

Eigen::AlignedBox3d CarveBounds(const Mesh& mesh, const CarveOptions& options) { return MakeGrid(mesh, options).box(); }

SunEvidence SunFreeSegments(const RayTracer& tracer, const Camera& camera, const ViewMaps& maps, const Image& visibility,
                            const Mask& valid,
                            const Eigen::Vector3d& sun_direction, const Eigen::AlignedBox3d& bounds, int view,
                            const SunEvidenceOptions& options) {
  const int w = maps.triangle_id.width(), h = maps.triangle_id.height();
  if (visibility.width() != w || visibility.height() != h || visibility.channels() < 1)
    throw Error(Format("sun-ray evidence: view ", view, ": visibility is ", visibility.width(), "x",
                       visibility.height(), ", the view maps ", w, "x", h));
  if (!valid.empty() && (valid.width() != w || valid.height() != h))
    throw Error(Format("sun-ray evidence: view ", view, ": the valid mask is not ", w, "x", h));
  if (!sun_direction.allFinite() || !(sun_direction.norm() > 0))
    throw Error("sun-ray evidence: the sun direction is zero or not finite");
  if (!(options.lit_v > options.shadow_v) || !(options.start_offset_m >= 0) || !(options.support_depth_m > 0) ||
      options.subpixel < 1 || options.subpixel > 8)
    throw Error("sun-ray evidence: options out of range (lit_v > shadow_v, start_offset_m >= 0, support_depth_m > 0, "
                "subpixel 1-8)");
  if (camera.width() != w || camera.height() != h)
    throw Error(Format("sun-ray evidence: view ", view, ": the camera is not ", w, "x", h));
  const Eigen::Vector3d eye = camera.center_world();
  const Eigen::Vector3d sun = sun_direction.normalized();
  const Mesh& mesh = tracer.mesh();
  SunEvidence out;
  std::vector<Eigen::Vector3f> shadow_origins;
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const int tri = maps.triangle_id.at(x, y);
      if (tri < 0 || (!valid.empty() && !valid.at(x, y))) continue;
      const float v = visibility.at(x, y, 0);
      if (!std::isfinite(v)) {
        ++out.nonfinite_pixels;
        continue;
      }
      const bool lit = v >= options.lit_v, shadow = v <= options.shadow_v;
      if (!lit && !shadow) continue;
      const float* b = maps.barycentric.pixel(x, y);
      Eigen::Vector3d p = Eigen::Vector3d::Zero();
      for (int c = 0; c < 3; ++c) p += double(b[c]) * mesh.vertices.row(mesh.triangles(tri, c)).cast<double>().transpose();
      const float* nw = maps.normal_world.pixel(x, y);
      const Eigen::Vector3d n(nw[0], nw[1], nw[2]);
      if (!p.allFinite() || !n.allFinite()) {
        ++out.nonfinite_pixels;
        continue;
      }
      if (!(n.dot(sun) >= options.min_sun_cosine)) {
        ++out.grazing_pixels;
        continue;
      }
      const Eigen::Vector3d from = p + options.start_offset_m * sun;
      if (lit) {
        // The pixel's whole footprint is lit: sub-pixel rays across it (on the proxy's tangent plane),
        // each to where it leaves the box (they start inside the proxy's bounds, or give nothing).
        const int k = options.subpixel;
        const double reach = 3.0 * (p - eye).norm() / std::max(1e-9, 0.5 * (camera.focal_x() + camera.focal_y()));
        bool any = false;
        for (int j = 0; j < k; ++j)
          for (int i = 0; i < k; ++i) {
            Eigen::Vector3d q = p;
            if (k > 1) {
              const Eigen::Vector2d sub(x + 0.5 + (i - 0.5 * (k - 1)) / k, y + 0.5 + (j - 0.5 * (k - 1)) / k);
              const std::optional<Eigen::Vector3d> ray = camera.WorldRayFromImage(sub);
              if (!ray) continue;
              const double denom = n.dot(*ray);
              if (!(std::abs(denom) > 1e-6)) continue;
              const double t = n.dot(p - eye) / denom;
              q = eye + t * *ray;
              if (!(t > 0) || !q.allFinite() || (q - p).norm() > reach) continue;
            }
            const Eigen::Vector3d from = q + options.start_offset_m * sun;
            if (!bounds.contains(from)) continue;
            double t_exit = std::numeric_limits<double>::infinity();
            for (int a = 0; a < 3; ++a) {
              if (std::abs(sun[a]) < 1e-12) continue;
              const double plane = sun[a] > 0 ? bounds.max()[a] : bounds.min()[a];
              t_exit = std::min(t_exit, (plane - from[a]) / sun[a]);
            }
            if (!(t_exit > 0) || !std::isfinite(t_exit)) continue;
            out.free.push_back({from, from + t_exit * sun, 1.0f, view});
            any = true;
          }
        out.lit_pixels += any;
      } else {
        shadow_origins.push_back(from.cast<float>());
        ++out.shadow_pixels;
      }
    }
  if (!shadow_origins.empty()) {
    const HitBatch hits = tracer.Intersect(ParallelRays(shadow_origins, sun.cast<float>()));
    for (size_t i = 0; i < shadow_origins.size(); ++i) {
      if (!std::isfinite(hits.t[i])) {
        ++out.shadow_without_hit;
        continue;
      }
      const Eigen::Vector3d hit = shadow_origins[i].cast<double>() + double(hits.t[i]) * sun;
      out.support.push_back({hit, hit + options.support_depth_m * sun, 1.0f, view});
    }
  }
  return out;
}

Mesh CarveProxy(const Mesh& mesh, const FreeSegments& evidence, const FreeSegments& support,
                const CarveOptions& options, CarveReport* report) {
  const auto start = std::chrono::steady_clock::now();
  const GridGeometry g = MakeGrid(mesh, options);  // validates the mesh and the options
  CarveReport local;
  CarveReport& r = report ? *report : local;
  r = CarveReport();
  r.voxel_m = g.voxel;
  r.grid = g.size;
  for (const FreeSegment& s : evidence) (UsableSegment(s) ? r.evidence_segments : r.rejected_segments)++;
  for (const FreeSegment& s : support) (UsableSegment(s) ? r.support_segments : r.rejected_segments)++;
  const auto finish = [&](Mesh out) {
    r.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    return out;
  };
  if (r.evidence_segments == 0) return finish(mesh);  // nothing shown free: the input, bit-identical

  // Per vertex: free depth along −n, sampled every half voxel from half a voxel in, capped.
  const Eigen::Index n = static_cast<Eigen::Index>(mesh.vertex_count());
  const Points3f normals = VertexNormals(mesh);  // raw (unfiltered) area-weighted normals
  const double step = 0.5 * g.voxel;
  const auto cell_of = [&](const Eigen::Vector3d& p, Eigen::Vector3i* cell) {
    const Eigen::Vector3d q = ((p - g.origin) / g.voxel).array().floor();
    if (!q.allFinite() || (q.array() < 0).any() || q.x() >= g.size.x() || q.y() >= g.size.y() || q.z() >= g.size.z())
      return false;
    *cell = q.cast<int>();
    return true;
  };
  // The blocks the probes reach, allocated in vertex order (deterministic).
  SparseCounts sparse;
  sparse.block_of.assign(g.block_count(), -1);
  int32_t allocated = 0;
  for (Eigen::Index v = 0; v < n; ++v) {
    const Eigen::Vector3d normal = normals.row(v).cast<double>().transpose();
    if (!(normal.norm() > 0.5)) continue;
    const Eigen::Vector3d p = mesh.vertices.row(v).cast<double>().transpose();
    for (double t = 0; t <= options.max_offset_m + step; t += step) {
      Eigen::Vector3i cell;
      if (!cell_of(p - t * normal, &cell)) continue;
      int32_t& b = sparse.block_of[sparse.Block(g, cell)];
      if (b < 0) b = allocated++;
    }
  }
  const size_t block_voxels = static_cast<size_t>(kBlock) * kBlock * kBlock;
  if (static_cast<size_t>(allocated) * block_voxels > options.max_voxels)
    throw Error(Format("proxy carving: the probes reach ", static_cast<size_t>(allocated) * block_voxels,
                       " voxels of ", g.voxel, " m, more than ", options.max_voxels, ": raise voxel_m"));
  sparse.free.assign(static_cast<size_t>(allocated) * block_voxels, 0.0f);
  sparse.held.assign(sparse.free.size(), 0.0f);
  r.memory_bytes = sizeof(int32_t) * sparse.block_of.size() + 2 * sizeof(float) * sparse.free.size();
  for (const FreeSegment& s : evidence)
    if (UsableSegment(s)) Rasterize(g, s, sparse, &sparse.free);
  for (const FreeSegment& s : support)
    if (UsableSegment(s)) Rasterize(g, s, sparse, &sparse.held);
  std::vector<uint8_t> is_free(sparse.free.size(), 0);
  for (size_t i = 0; i < sparse.free.size(); ++i) {
    r.evidence_voxels += sparse.free[i] > 0;
    if (sparse.free[i] < options.min_free) continue;
    if (sparse.free[i] >= options.support_ratio * sparse.held[i]) {
      is_free[i] = 1;
      ++r.free_voxels;
    } else {
      ++r.protected_voxels;
    }
  }
  const auto free_at = [&](const Eigen::Vector3d& p) {
    Eigen::Vector3i cell;
    if (!cell_of(p, &cell)) return false;
    const int64_t slot = sparse.Slot(g, cell);
    return slot >= 0 && is_free[static_cast<size_t>(slot)] != 0;
  };

  Eigen::VectorXd depth = Eigen::VectorXd::Zero(n), weight = Eigen::VectorXd::Zero(n);
  std::vector<uint8_t> has_normal(static_cast<size_t>(n), 0);
  // The proxy's thickness behind each free vertex (closest hit along −n; +inf for an open side).
  std::vector<Eigen::Vector3f> probe_origins;
  std::vector<Eigen::Index> probe_vertex;
  for (Eigen::Index v = 0; v < n; ++v) {
    const Eigen::Vector3d normal = normals.row(v).cast<double>().transpose();
    if (!(normal.norm() > 0.5)) continue;
    has_normal[v] = 1;
    weight[v] = 1.0;
    ++r.tested_vertices;
    const Eigen::Vector3d p = mesh.vertices.row(v).cast<double>().transpose();
    if (!free_at(p - step * normal)) continue;
    ++r.free_vertices;
    probe_origins.push_back(p.cast<float>());
    probe_vertex.push_back(v);
  }
  std::vector<float> thickness(probe_origins.size(), std::numeric_limits<float>::infinity());
  if (!probe_origins.empty()) {
    const RayTracer tracer(mesh, "proxy carving");
    RayBatch rays;
    rays.origins.resize(static_cast<Eigen::Index>(probe_origins.size()), 3);
    rays.directions.resize(static_cast<Eigen::Index>(probe_origins.size()), 3);
    for (size_t i = 0; i < probe_origins.size(); ++i) {
      rays.origins.row(static_cast<Eigen::Index>(i)) = probe_origins[i].transpose();
      rays.directions.row(static_cast<Eigen::Index>(i)) = -normals.row(probe_vertex[i]);
    }
    rays.t_near = static_cast<float>(std::min(1e-3, 0.1 * step));  // past the vertex's own triangles
    const HitBatch hits = tracer.Intersect(rays);
    for (size_t i = 0; i < probe_origins.size(); ++i) thickness[i] = hits.t[i];
  }
  for (size_t i = 0; i < probe_vertex.size(); ++i) {
    const Eigen::Index v = probe_vertex[i];
    const Eigen::Vector3d normal = normals.row(v).cast<double>().transpose();
    const Eigen::Vector3d p = mesh.vertices.row(v).cast<double>().transpose();
    const double half_thickness = std::isfinite(thickness[i]) ? 0.5 * thickness[i] : std::numeric_limits<double>::infinity();
    const double cap = std::min(options.max_offset_m, half_thickness);
    double reach = 0;
    bool stopped = false;
    for (double s = step; s <= cap + 1e-12; s += step) {
      if (!free_at(p - s * normal)) {
        stopped = true;
        break;
      }
      reach = s;
    }
    if (!stopped) {
      reach = cap;  // free all the way to the cap: the cap
      (half_thickness < options.max_offset_m ? r.capped_by_thickness : r.capped_by_max)++;
    }
    depth[v] = reach;
  }

  // Denoise: the screened smoothing of the free depths, never deeper than a vertex's own free depth.
  const Eigen::VectorXd smooth = SmoothVertexOffsets(mesh, depth, weight, options.smoothing, &r.solve);
  Mesh out = mesh;
  std::vector<double> moved;
  double total = 0;
  for (Eigen::Index v = 0; v < n; ++v) {
    if (!has_normal[v] || !(depth[v] > 0)) continue;
    const double d = std::isfinite(smooth[v]) ? std::clamp(smooth[v], 0.0, depth[v]) : 0.0;
    if (!(d > 0)) continue;
    out.vertices.row(v) -= (d * normals.row(v).cast<double>()).cast<float>();
    total += d;
    if (d >= 0.005) moved.push_back(d);
  }
  r.moved_vertices = moved.size();
  r.mean_offset_m = n > 0 ? total / static_cast<double>(n) : 0.0;
  if (!moved.empty()) {
    std::sort(moved.begin(), moved.end());
    r.median_offset_m = moved[moved.size() / 2];
    r.p95_offset_m = moved[std::min(moved.size() - 1, moved.size() * 95 / 100)];
    r.max_offset_m = moved.back();
  }
  return finish(std::move(out));
}

}  // namespace sunshift
