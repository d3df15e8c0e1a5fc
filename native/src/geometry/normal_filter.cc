#include "geometry/normal_filter.h"

#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "core/error.h"

namespace sunshift {
namespace {

constexpr double kPi = 3.14159265358979323846;

// Faces sharing at least one vertex with each face (itself included), as CSR rows sorted by index.
void FaceNeighbours(const Mesh& mesh, std::vector<int>* start, std::vector<int>* list) {
  const Eigen::Index nv = mesh.vertices.rows(), nf = mesh.triangles.rows();
  std::vector<int> vstart(static_cast<size_t>(nv) + 1, 0);
  for (Eigen::Index f = 0; f < nf; ++f)
    for (int k = 0; k < 3; ++k) ++vstart[static_cast<size_t>(mesh.triangles(f, k)) + 1];
  for (size_t v = 0; v < static_cast<size_t>(nv); ++v) vstart[v + 1] += vstart[v];
  std::vector<int> vfaces(vstart.back()), fill(vstart.begin(), vstart.end() - 1);
  for (Eigen::Index f = 0; f < nf; ++f)
    for (int k = 0; k < 3; ++k) vfaces[static_cast<size_t>(fill[static_cast<size_t>(mesh.triangles(f, k))]++)] = static_cast<int>(f);
  start->assign(1, 0);
  list->clear();
  std::vector<int> ring;
  for (Eigen::Index f = 0; f < nf; ++f) {
    ring.clear();
    for (int k = 0; k < 3; ++k) {
      const size_t v = static_cast<size_t>(mesh.triangles(f, k));
      ring.insert(ring.end(), vfaces.begin() + vstart[v], vfaces.begin() + vstart[v + 1]);
    }
    std::sort(ring.begin(), ring.end());
    ring.erase(std::unique(ring.begin(), ring.end()), ring.end());
    list->insert(list->end(), ring.begin(), ring.end());
    start->push_back(static_cast<int>(list->size()));
  }
}

// Zheng et al.'s σ_c: the mean centroid distance of faces sharing an edge (two common vertices).
double MeanAdjacentCentroidDistance(const Mesh& mesh, const Eigen::MatrixXd& centroid, const std::vector<int>& start,
                                    const std::vector<int>& list) {
  double sum = 0.0;
  size_t count = 0;
  for (Eigen::Index f = 0; f < mesh.triangles.rows(); ++f)
    for (int e = start[static_cast<size_t>(f)]; e < start[static_cast<size_t>(f) + 1]; ++e) {
      const int g = list[static_cast<size_t>(e)];
      if (g <= f) continue;
      int shared = 0;
      for (int a = 0; a < 3; ++a)
        for (int b = 0; b < 3; ++b) shared += mesh.triangles(f, a) == mesh.triangles(g, b);
      if (shared < 2) continue;
      sum += (centroid.row(f) - centroid.row(g)).norm();
      ++count;
    }
  return count > 0 ? sum / static_cast<double>(count) : 0.0;
}

}  // namespace

Points3f FilteredTriangleNormals(const Mesh& mesh, const NormalFilterOptions& options, NormalFilterReport* report) {
  if (options.iterations < 0) throw Error(Format("normal filter: iterations ", options.iterations, " is negative"));
  if (!(options.range_sigma_deg > 0.0 && options.range_sigma_deg < 180.0) ||
      !(options.range_cutoff_deg > 0.0 && options.range_cutoff_deg <= 180.0) || !(options.spatial_sigma_scale > 0.0) ||
      !(options.tolerance_deg >= 0.0))
    throw Error(Format("normal filter: range sigma ", options.range_sigma_deg, "° must be in (0, 180), cutoff ",
                       options.range_cutoff_deg, "° in (0, 180], spatial scale ", options.spatial_sigma_scale,
                       " and tolerance ", options.tolerance_deg, "° positive"));
  NormalFilterReport local;
  NormalFilterReport& r = report ? *report : local;
  r = NormalFilterReport();
  const Eigen::Index nf = mesh.triangles.rows();
  Points3f normals = TriangleNormals(mesh);
  if (options.iterations == 0 || nf == 0) return normals;

  Eigen::MatrixXd n = normals.cast<double>(), centroid(nf, 3);
  Eigen::VectorXd area(nf);
  for (Eigen::Index f = 0; f < nf; ++f) {
    const Eigen::Vector3d a = mesh.vertices.row(mesh.triangles(f, 0)).cast<double>();
    const Eigen::Vector3d b = mesh.vertices.row(mesh.triangles(f, 1)).cast<double>();
    const Eigen::Vector3d c = mesh.vertices.row(mesh.triangles(f, 2)).cast<double>();
    centroid.row(f) = ((a + b + c) / 3.0).transpose();
    area[f] = n.row(f).squaredNorm() > 0.0 ? 0.5 * (b - a).cross(c - a).norm() : 0.0;
    r.degenerate_triangles += area[f] == 0.0;
  }
  std::vector<int> start, list;
  FaceNeighbours(mesh, &start, &list);
  r.spatial_sigma_m = options.spatial_sigma_scale * MeanAdjacentCentroidDistance(mesh, centroid, start, list);
  const double chord = 2.0 * std::sin(0.5 * options.range_sigma_deg * kPi / 180.0);
  const double inv_range = 1.0 / (2.0 * chord * chord);
  const double cutoff_chord = 2.0 * std::sin(0.5 * options.range_cutoff_deg * kPi / 180.0);
  const double cutoff2 = options.range_cutoff_deg >= 180.0 ? 4.0 + 1e-9 : cutoff_chord * cutoff_chord;
  // A mesh whose faces all cancel has no spacing; its spatial kernel is then flat (1).
  const double inv_spatial = r.spatial_sigma_m > 0.0 ? 1.0 / (2.0 * r.spatial_sigma_m * r.spatial_sigma_m) : 0.0;
  const double tolerance_cos = std::cos(options.tolerance_deg * kPi / 180.0);

  Eigen::MatrixXd next(nf, 3);
  std::vector<double> min_cos(static_cast<size_t>(nf));
  r.converged = false;
  for (int it = 0; it < options.iterations; ++it) {
    // Jacobi: every face reads the previous iteration only, so the result is order- and thread-free.
    tbb::parallel_for(Eigen::Index(0), nf, [&](Eigen::Index f) {
      min_cos[static_cast<size_t>(f)] = 1.0;
      if (area[f] == 0.0) {
        next.row(f) = n.row(f);
        return;
      }
      Eigen::RowVector3d sum = Eigen::RowVector3d::Zero();
      for (int e = start[static_cast<size_t>(f)]; e < start[static_cast<size_t>(f) + 1]; ++e) {
        const int g = list[static_cast<size_t>(e)];
        if (area[g] == 0.0) continue;
        const double ds = (centroid.row(f) - centroid.row(g)).squaredNorm();
        const double dr = (n.row(f) - n.row(g)).squaredNorm();
        if (dr > cutoff2) continue;
        sum += area[g] * std::exp(-ds * inv_spatial - dr * inv_range) * n.row(g);
      }
      const double length = sum.norm();
      // The face itself has weight area > 0, so sum only vanishes if neighbours cancel it exactly.
      next.row(f) = length > 1e-300 ? Eigen::RowVector3d(sum / length) : Eigen::RowVector3d(n.row(f));
      min_cos[static_cast<size_t>(f)] = next.row(f).dot(n.row(f));
    });
    n.swap(next);
    const double worst = *std::min_element(min_cos.begin(), min_cos.end());
    r.iterations = it + 1;
    r.last_change_deg = std::acos(std::clamp(worst, -1.0, 1.0)) * 180.0 / kPi;
    if (worst >= tolerance_cos) {
      r.converged = true;
      break;
    }
  }
  return n.cast<float>();
}

Points3f VertexNormals(const Mesh& mesh, const NormalFilterOptions& options, NormalFilterReport* report) {
  Eigen::MatrixXd sum = Eigen::MatrixXd::Zero(mesh.vertices.rows(), 3);
  if (options.iterations == 0) {
    if (report) *report = NormalFilterReport();
    for (Eigen::Index f = 0; f < mesh.triangles.rows(); ++f) {
      const Eigen::Vector3d a = mesh.vertices.row(mesh.triangles(f, 0)).cast<double>();
      const Eigen::Vector3d b = mesh.vertices.row(mesh.triangles(f, 1)).cast<double>();
      const Eigen::Vector3d c = mesh.vertices.row(mesh.triangles(f, 2)).cast<double>();
      const Eigen::Vector3d area_normal = (b - a).cross(c - a);  // length = 2 area: area weighting
      for (int k = 0; k < 3; ++k) sum.row(mesh.triangles(f, k)) += area_normal.transpose();
    }
  } else {
    const Points3f filtered = FilteredTriangleNormals(mesh, options, report);
    for (Eigen::Index f = 0; f < mesh.triangles.rows(); ++f) {
      const Eigen::Vector3d a = mesh.vertices.row(mesh.triangles(f, 0)).cast<double>();
      const Eigen::Vector3d b = mesh.vertices.row(mesh.triangles(f, 1)).cast<double>();
      const Eigen::Vector3d c = mesh.vertices.row(mesh.triangles(f, 2)).cast<double>();
      const double twice_area = (b - a).cross(c - a).norm();
      const Eigen::RowVector3d weighted = twice_area * filtered.row(f).cast<double>();
      for (int k = 0; k < 3; ++k) sum.row(mesh.triangles(f, k)) += weighted;
    }
  }
  Points3f normals(mesh.vertices.rows(), 3);
  for (Eigen::Index i = 0; i < sum.rows(); ++i) {
    const double length = sum.row(i).norm();
    normals.row(i) = length > 1e-20 ? Eigen::RowVector3f((sum.row(i) / length).cast<float>())
                                    : Eigen::RowVector3f::Zero();
  }
  return normals;
}

}  // namespace sunshift
