#include "geometry/proxy_refine.h"

#include <tbb/parallel_for.h>

#include <Eigen/IterativeLinearSolvers>
#include <Eigen/SparseCore>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>

#include "core/error.h"
#include "geometry/normal_filter.h"
#include "geometry/raytracer.h"
#include "geometry/view_maps.h"

namespace sunshift {
namespace {

// Bilinear RGB at a pixel position (COLMAP convention: pixel (i, j)'s centre at (i + 0.5, j + 0.5));
// false outside the image or where a contributing pixel is invalid (clipped, NaN).
bool SampleRgb(const Image& rgb, const Mask& valid, const Eigen::Vector2d& pixel, Eigen::Vector3d* out) {
  const double x = pixel.x() - 0.5, y = pixel.y() - 0.5;
  if (!(x >= 0.0 && y >= 0.0 && x <= rgb.width() - 1.0 && y <= rgb.height() - 1.0)) return false;
  const int x0 = std::min(static_cast<int>(x), rgb.width() - 2 < 0 ? 0 : rgb.width() - 2);
  const int y0 = std::min(static_cast<int>(y), rgb.height() - 2 < 0 ? 0 : rgb.height() - 2);
  const int x1 = std::min(x0 + 1, rgb.width() - 1), y1 = std::min(y0 + 1, rgb.height() - 1);
  const double fx = x - x0, fy = y - y0;
  const int xs[4] = {x0, x1, x0, x1}, ys[4] = {y0, y0, y1, y1};
  const double ws[4] = {(1 - fx) * (1 - fy), fx * (1 - fy), (1 - fx) * fy, fx * fy};
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  for (int k = 0; k < 4; ++k) {
    if (!valid.empty() && !valid.at(xs[k], ys[k])) return false;
    const float* p = rgb.pixel(xs[k], ys[k]);
    sum += ws[k] * Eigen::Vector3d(p[0], p[1], p[2]);
  }
  *out = sum;
  return true;
}

struct VertexViews {
  std::vector<std::vector<int>> views;  // per vertex, the views that see it
  std::vector<float> footprint_m;       // per vertex, one pixel's size on the surface, closest view
};

VertexViews SeeingViews(const Mesh& mesh, const std::vector<View>& views, const GatherOptions& options) {
  const RayTracer tracer(mesh, "proxy refinement");
  std::vector<ViewMaps> maps;
  for (const View& view : views) maps.push_back(RenderViewMaps(tracer, view.camera));
  const VertexRadiance gathered = GatherVertexRadiance(mesh, views, maps, options);
  VertexViews out;
  out.views.resize(mesh.vertex_count());
  out.footprint_m.assign(mesh.vertex_count(), std::numeric_limits<float>::infinity());
  for (size_t k = 0; k < views.size(); ++k) {
    const Camera& camera = views[k].camera;
    const double focal = 0.5 * (camera.focal_x() + camera.focal_y());
    for (const ViewSample& s : gathered.view_samples[k]) {
      out.views[s.vertex].push_back(static_cast<int>(k));
      const Eigen::Vector3d p = mesh.vertices.row(s.vertex).cast<double>().transpose();
      const double depth = (camera.camera_from_world_rotation() * p + camera.camera_from_world_translation()).z();
      if (depth > 0 && focal > 0)
        out.footprint_m[s.vertex] = std::min(out.footprint_m[s.vertex], static_cast<float>(depth / focal));
    }
  }
  return out;
}

// Brightness-normalised colour variance across `seeing` views of a 3x3 patch centred on `centre` in
// the plane spanned by t1, t2 (spacing h); NaN where fewer than two views sample the patch centre.
double PhotoCost(const std::vector<View>& views, const std::vector<int>& seeing, const Eigen::Vector3d& centre,
                 const Eigen::Vector3d& t1, const Eigen::Vector3d& t2, double h, int radius, double floor) {
  double total = 0;
  int samples = 0;
  for (int a = -radius; a <= radius; ++a)
    for (int b = -radius; b <= radius; ++b) {
      const Eigen::Vector3d p = centre + h * (a * t1 + b * t2);
      Eigen::Vector3d sum = Eigen::Vector3d::Zero(), sum_sq = Eigen::Vector3d::Zero();
      int n = 0;
      for (const int k : seeing) {
        const std::optional<Eigen::Vector2d> px = views[k].camera.ImageFromWorld(p);
        Eigen::Vector3d c;
        if (!px || !SampleRgb(views[k].image.rgb, views[k].image.valid, *px, &c)) continue;
        sum += c;
        sum_sq += c.cwiseProduct(c);
        ++n;
      }
      if (n < 2) {
        if (a == 0 && b == 0) return std::numeric_limits<double>::quiet_NaN();
        continue;
      }
      const Eigen::Vector3d mean = sum / n;
      const double variance = std::max(0.0, (sum_sq / n - mean.cwiseProduct(mean)).sum());
      total += variance / (mean.squaredNorm() + floor * floor);
      ++samples;
    }
  return samples > 0 ? total / samples : std::numeric_limits<double>::quiet_NaN();
}

}  // namespace

// Screened graph-Laplacian smoothing (proxy_refine.h): (W + μI + λL) x = W d by conjugate gradients.
Eigen::VectorXd SmoothVertexOffsets(const Mesh& mesh, const Eigen::VectorXd& target, const Eigen::VectorXd& weight,
                                    const ScreenedSmoothing& options, SmoothingSolve* solve) {
  const Eigen::Index n = static_cast<Eigen::Index>(mesh.vertex_count());
  if (target.size() != n || weight.size() != n)
    throw Error(Format("offset smoothing: ", target.size(), " offsets and ", weight.size(), " weights for ", n,
                       " vertices"));
  if (!(options.smoothness >= 0) || !(options.screening > 0) || !(options.cg_tolerance > 0) ||
      options.cg_max_iterations < 1)
    throw Error("offset smoothing: options out of range (smoothness >= 0, screening > 0, cg_tolerance > 0, "
                "cg_max_iterations >= 1)");
  SmoothingSolve local;
  SmoothingSolve& out = solve ? *solve : local;
  out = SmoothingSolve();
  std::vector<Eigen::Triplet<double>> entries;
  entries.reserve(static_cast<size_t>(mesh.triangles.rows()) * 12 + static_cast<size_t>(n));
  for (Eigen::Index v = 0; v < n; ++v) entries.emplace_back(v, v, weight[v] + options.screening);
  // Each undirected edge appears in up to two triangles: count it once per triangle side (a manifold
  // interior edge gets weight 2λ, a border edge λ; the scale is absorbed by λ).
  const double lambda = options.smoothness;
  for (Eigen::Index t = 0; t < mesh.triangles.rows(); ++t)
    for (int e = 0; e < 3; ++e) {
      const int i = mesh.triangles(t, e), j = mesh.triangles(t, (e + 1) % 3);
      if (i == j) continue;
      entries.emplace_back(i, i, lambda);
      entries.emplace_back(j, j, lambda);
      entries.emplace_back(i, j, -lambda);
      entries.emplace_back(j, i, -lambda);
    }
  Eigen::SparseMatrix<double, Eigen::RowMajor> a(n, n);
  a.setFromTriplets(entries.begin(), entries.end());
  const Eigen::VectorXd b = weight.cwiseProduct(target);
  if (!(b.squaredNorm() > 0)) {
    out.converged = true;
    return Eigen::VectorXd::Zero(n);
  }
  Eigen::ConjugateGradient<Eigen::SparseMatrix<double, Eigen::RowMajor>, Eigen::Lower | Eigen::Upper> cg;
  cg.setTolerance(options.cg_tolerance);
  cg.setMaxIterations(options.cg_max_iterations);
  cg.compute(a);
  const Eigen::VectorXd x = cg.solve(b);
  out.iterations = static_cast<int>(cg.iterations());
  out.residual = (b - a * x).norm() / b.norm();
  out.converged = cg.info() == Eigen::Success;
  return x;
}

ProxyRefineResult RefineProxy(const Mesh& mesh, const std::vector<View>& views, const ProxyRefineOptions& options) {
  ValidateMesh(mesh, "proxy refinement");
  if (views.empty()) throw Error("proxy refinement: no views to refine the proxy from");
  for (const View& view : views)
    if (view.image.rgb.width() != view.camera.width() || view.image.rgb.height() != view.camera.height() ||
        view.image.rgb.channels() != 3)
      throw Error(Format("proxy refinement: ", view.name, ": the photo is not loaded or does not match its camera"));
  if (!(options.max_offset_m > 0) || !(options.step_m > 0) || options.step_m > options.max_offset_m ||
      options.rounds < 0 || options.min_views < 2 || options.patch_radius < 0 || options.patch_radius > 8 || !(options.smoothness >= 0) || !(options.screening > 0) ||
      !(options.cg_tolerance > 0) || options.cg_max_iterations < 1 || !(options.brightness_floor > 0))
    throw Error("proxy refinement: options out of range (max_offset_m > 0, 0 < step_m <= max_offset_m, rounds >= 0, "
                "min_views >= 2, smoothness >= 0, screening > 0, cg_tolerance > 0, cg_max_iterations >= 1, "
                "brightness_floor > 0, patch_radius 0-8)");
  ProxyRefineResult result;
  result.mesh = mesh;
  const Eigen::Index n = static_cast<Eigen::Index>(mesh.vertex_count());
  std::vector<double> total(static_cast<size_t>(n), 0.0);
  const int half = static_cast<int>(std::floor(options.max_offset_m / options.step_m + 1e-9));

  for (int r = 0; r < options.rounds; ++r) {
    const auto start = std::chrono::steady_clock::now();
    ProxyRefineRound round;
    const Mesh& current = result.mesh;
    const Points3f normals = VertexNormals(current);
    const VertexViews seen = SeeingViews(current, views, options.visibility);
    Eigen::VectorXd best = Eigen::VectorXd::Zero(n), weight = Eigen::VectorXd::Zero(n);
    std::vector<double> cost_zero(static_cast<size_t>(n), std::numeric_limits<double>::quiet_NaN());
    std::vector<double> cost_best(static_cast<size_t>(n), std::numeric_limits<double>::quiet_NaN());
    tbb::parallel_for(Eigen::Index(0), n, [&](Eigen::Index v) {
      const Eigen::Vector3d normal = normals.row(v).cast<double>().transpose();
      // Seen by fewer than min_views views: anchored at offset 0 (weight 1), and not moved below.
      weight[v] = 1.0;
      if (static_cast<int>(seen.views[v].size()) < options.min_views || !(normal.norm() > 0.5) ||
          !std::isfinite(seen.footprint_m[v]))
        return;
      weight[v] = 0.0;
      const Eigen::Vector3d t1 = normal.unitOrthogonal(), t2 = normal.cross(t1);
      const Eigen::Vector3d p = current.vertices.row(v).cast<double>().transpose();
      const double h = seen.footprint_m[v];
      double sum = 0, lowest = std::numeric_limits<double>::infinity();
      int count = 0, lowest_k = 0;
      for (int k = -half; k <= half; ++k) {
        const double d = k * options.step_m;
        if (std::abs(total[v] + d) > options.max_offset_m + 1e-9) continue;
        const double c = PhotoCost(views, seen.views[v], p + d * normal, t1, t2, h, options.patch_radius,
                                   options.brightness_floor);
        if (!std::isfinite(c)) continue;
        if (k == 0) cost_zero[v] = c;
        sum += c;
        ++count;
        // Ties go to the smaller |d| (k = 0 first among equals): no move without evidence.
        if (c < lowest || (c == lowest && std::abs(k) < std::abs(lowest_k))) {
          lowest = c;
          lowest_k = k;
        }
      }
      if (count < 2 || !std::isfinite(cost_zero[v])) {
        cost_zero[v] = std::numeric_limits<double>::quiet_NaN();
        weight[v] = 1.0;
        return;
      }
      const double mean = sum / count;
      best[v] = lowest_k * options.step_m;
      cost_best[v] = lowest;
      weight[v] = mean > 0 ? std::clamp((mean - lowest) / mean, 0.0, 1.0) : 0.0;
    });
    double zero_sum = 0, best_sum = 0;
    for (Eigen::Index v = 0; v < n; ++v) {
      if (!std::isfinite(cost_zero[v])) continue;
      ++round.searched_vertices;
      round.confident_vertices += weight[v] > 0;  // (anchored vertices have no cost_zero)
      zero_sum += cost_zero[v];
      best_sum += cost_best[v];
    }
    if (round.searched_vertices > 0) {
      round.mean_cost_at_zero = zero_sum / round.searched_vertices;
      round.mean_cost_at_best = best_sum / round.searched_vertices;
    }
    SmoothingSolve solve;
    const Eigen::VectorXd x = SmoothVertexOffsets(
        current, best, weight, {options.smoothness, options.screening, options.cg_tolerance, options.cg_max_iterations},
        &solve);
    round.cg_iterations = solve.iterations;
    round.cg_residual = solve.residual;
    round.cg_converged = solve.converged;

    // Apply, within the cumulative bound; statistics over the searched vertices.
    Mesh moved = current;
    std::vector<double> magnitudes;
    double signed_sum = 0;
    for (Eigen::Index v = 0; v < n; ++v) {
      const Eigen::Vector3d normal = normals.row(v).cast<double>().transpose();
      if (!(normal.norm() > 0.5) || !std::isfinite(x[v]) || !std::isfinite(cost_zero[v])) continue;
      const double step = std::clamp(total[v] + x[v], -options.max_offset_m, options.max_offset_m) - total[v];
      total[v] += step;
      moved.vertices.row(v) += (step * normal).cast<float>().transpose();
      if (std::isfinite(cost_zero[v])) {
        magnitudes.push_back(std::abs(step));
        signed_sum += step;
      }
    }
    if (!magnitudes.empty()) {
      std::sort(magnitudes.begin(), magnitudes.end());
      double s = 0;
      for (const double m : magnitudes) s += m;
      round.mean_abs_offset_m = s / magnitudes.size();
      round.p95_abs_offset_m = magnitudes[std::min(magnitudes.size() - 1, magnitudes.size() * 95 / 100)];
      round.max_abs_offset_m = magnitudes.back();
      round.mean_signed_offset_m = signed_sum / magnitudes.size();
    }
    result.mesh = std::move(moved);
    round.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    result.rounds.push_back(round);
  }
  result.offset_m.assign(total.begin(), total.end());
  double abs_sum = 0;
  for (const double t : total) {
    abs_sum += std::abs(t);
    result.moved_vertices += std::abs(t) >= 0.5 * options.step_m;
  }
  result.mean_abs_offset_m = n > 0 ? abs_sum / static_cast<double>(n) : 0.0;
  return result;
}

}  // namespace sunshift
