#include "geometry/normal_filter.h"

#include <gtest/gtest.h>

#include <cmath>
#include <map>
#include <random>
#include <tuple>
#include <vector>

#include "core/error.h"

namespace sunshift {
namespace {

constexpr double kDeg = 180.0 / 3.14159265358979323846;

// A welded unit cube [0, 1]^3 of n x n cells per side (2 triangles each, counter-clockwise seen from
// outside), and each triangle's true outward normal.
struct Box {
  Mesh mesh;
  std::vector<Eigen::Vector3f> true_normal;
  std::vector<bool> at_edge;  // the triangle touches one of the cube's 12 edges
};

Box GridBox(int n) {
  Box box;
  std::map<std::tuple<int, int, int>, int> index;
  std::vector<Eigen::Vector3f> verts;
  std::vector<Eigen::Vector3i> tris;
  auto vertex = [&](const Eigen::Vector3i& p) {
    const auto key = std::make_tuple(p.x(), p.y(), p.z());
    const auto it = index.find(key);
    if (it != index.end()) return it->second;
    verts.push_back(p.cast<float>() / static_cast<float>(n));
    return index[key] = static_cast<int>(verts.size()) - 1;
  };
  for (int axis = 0; axis < 3; ++axis)
    for (int side = 0; side < 2; ++side) {
      const int u_axis = (axis + 1) % 3, v_axis = (axis + 2) % 3;
      Eigen::Vector3f normal = Eigen::Vector3f::Zero();
      normal[axis] = side ? 1.0f : -1.0f;
      for (int i = 0; i < n; ++i)
        for (int j = 0; j < n; ++j) {
          Eigen::Vector3i c[4];
          const int du[4] = {0, 1, 1, 0}, dv[4] = {0, 0, 1, 1};
          for (int k = 0; k < 4; ++k) {
            c[k] = Eigen::Vector3i::Zero();
            c[k][axis] = side * n;
            c[k][u_axis] = i + du[k];
            c[k][v_axis] = j + dv[k];
          }
          int q[4];
          for (int k = 0; k < 4; ++k) q[k] = vertex(c[k]);
          // (u, v, axis) is right-handed: u x v = +axis, so (0,1,2) faces +axis.
          const Eigen::Vector3i t0 = side ? Eigen::Vector3i(q[0], q[1], q[2]) : Eigen::Vector3i(q[0], q[2], q[1]);
          const Eigen::Vector3i t1 = side ? Eigen::Vector3i(q[0], q[2], q[3]) : Eigen::Vector3i(q[0], q[3], q[2]);
          const bool edge = i == 0 || j == 0 || i == n - 1 || j == n - 1;
          for (const Eigen::Vector3i& t : {t0, t1}) {
            tris.push_back(t);
            box.true_normal.push_back(normal);
            box.at_edge.push_back(edge);
          }
        }
    }
  box.mesh.vertices.resize(static_cast<Eigen::Index>(verts.size()), 3);
  for (size_t v = 0; v < verts.size(); ++v) box.mesh.vertices.row(static_cast<Eigen::Index>(v)) = verts[v].transpose();
  box.mesh.triangles.resize(static_cast<Eigen::Index>(tris.size()), 3);
  for (size_t t = 0; t < tris.size(); ++t) box.mesh.triangles.row(static_cast<Eigen::Index>(t)) = tris[t].transpose();
  return box;
}

// Every vertex moved by N(0, sigma) along its (unfiltered) vertex normal, as the generator's
// degrade.py add_noise does to the proxy.
void AddNormalNoise(Mesh* mesh, double sigma, unsigned seed) {
  const Points3f normals = VertexNormals(*mesh);
  std::mt19937 rng(seed);
  std::normal_distribution<float> noise(0.0f, static_cast<float>(sigma));
  for (Eigen::Index v = 0; v < mesh->vertices.rows(); ++v) mesh->vertices.row(v) += noise(rng) * normals.row(v);
}

// Mean angle (degrees) between the triangles' normals and the true ones, over `edge` or interior triangles.
double MeanErrorDeg(const Points3f& normals, const Box& box, bool edge) {
  double sum = 0.0;
  int count = 0;
  for (Eigen::Index t = 0; t < normals.rows(); ++t) {
    if (box.at_edge[static_cast<size_t>(t)] != edge) continue;
    const double c = normals.row(t).cast<double>().dot(box.true_normal[static_cast<size_t>(t)].cast<double>());
    sum += std::acos(std::clamp(c, -1.0, 1.0)) * kDeg;
    ++count;
  }
  return sum / count;
}

TEST(NormalFilter, OffIsTheRawNormals) {
  Box box = GridBox(4);
  AddNormalNoise(&box.mesh, 0.02, 7);
  NormalFilterReport report;
  const Points3f raw = FilteredTriangleNormals(box.mesh, {}, &report);
  EXPECT_EQ(report.iterations, 0);
  EXPECT_TRUE((raw.array() == TriangleNormals(box.mesh).array()).all());
  // Vertex normals without the filter: the area-weighted sum of the raw triangles, as gather had them.
  const Points3f vn = VertexNormals(box.mesh);
  const Eigen::Index v = box.mesh.triangles(0, 0);
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  for (Eigen::Index t = 0; t < box.mesh.triangles.rows(); ++t)
    for (int k = 0; k < 3; ++k)
      if (box.mesh.triangles(t, k) == v) {
        const Eigen::Vector3d a = box.mesh.vertices.row(box.mesh.triangles(t, 0)).cast<double>();
        const Eigen::Vector3d b = box.mesh.vertices.row(box.mesh.triangles(t, 1)).cast<double>();
        const Eigen::Vector3d c = box.mesh.vertices.row(box.mesh.triangles(t, 2)).cast<double>();
        sum += (b - a).cross(c - a);
      }
  EXPECT_LT((vn.row(v).cast<double>().transpose() - sum.normalized()).norm(), 1e-6);
}

// The filter's purpose: a noisy box's faces get their true normals back, the corners survive.
TEST(NormalFilter, NoisyBoxKeepsItsCornersAndLosesItsNoise) {
  Box box = GridBox(10);  // 10 cm cells on a 1 m cube
  AddNormalNoise(&box.mesh, 0.02, 1);  // the courtyard's level-2 noise: σ 2 cm on ~8-10 cm triangles
  const Points3f raw = TriangleNormals(box.mesh);
  NormalFilterOptions options;
  options.iterations = 10;
  NormalFilterReport report;
  const Points3f filtered = FilteredTriangleNormals(box.mesh, options, &report);
  const double raw_interior = MeanErrorDeg(raw, box, false), raw_edge = MeanErrorDeg(raw, box, true);
  const double interior = MeanErrorDeg(filtered, box, false), edge = MeanErrorDeg(filtered, box, true);
  std::printf("mean normal error (deg): interior %.2f -> %.2f, along the cube's edges %.2f -> %.2f; "
              "%d iterations, last change %.4f deg, sigma_s %.4f m\n",
              raw_interior, interior, raw_edge, edge, report.iterations, report.last_change_deg, report.spatial_sigma_m);
  EXPECT_GT(raw_interior, 10.0);  // the noise is real: ~15-20° per triangle
  EXPECT_LT(interior, raw_interior / 3.0);
  // Corners: the triangles along the edges neither average with the perpendicular side (45° off)
  // nor stay as noisy as they were.
  EXPECT_LT(edge, 8.0);
  EXPECT_LT(edge, raw_edge / 2.0);
  EXPECT_GT(report.spatial_sigma_m, 0.03);  // the centroid spacing of 10-cm cells split in two
  EXPECT_LT(report.spatial_sigma_m, 0.1);
  EXPECT_TRUE(filtered.allFinite());
  // Same input, same bytes (Jacobi iterations in parallel).
  EXPECT_TRUE((FilteredTriangleNormals(box.mesh, options).array() == filtered.array()).all());
}

TEST(NormalFilter, IterationCapToleranceAndReport) {
  Box box = GridBox(6);
  AddNormalNoise(&box.mesh, 0.03, 3);
  NormalFilterOptions options;
  options.iterations = 3;
  options.tolerance_deg = 0.0;
  NormalFilterReport report;
  FilteredTriangleNormals(box.mesh, options, &report);
  EXPECT_EQ(report.iterations, 3);  // the cap
  EXPECT_FALSE(report.converged);
  EXPECT_GT(report.last_change_deg, 0.0);
  // A flat patch is a fixed point: the first iteration moves nothing and the filter stops there.
  Box clean = GridBox(6);
  Mesh flat;
  flat.vertices = clean.mesh.vertices;
  flat.triangles = clean.mesh.triangles.topRows(2 * 6 * 6);  // the x = 0 side
  options.iterations = 100;
  options.tolerance_deg = 0.01;
  FilteredTriangleNormals(flat, options, &report);
  EXPECT_TRUE(report.converged);
  EXPECT_EQ(report.iterations, 1);
  EXPECT_LE(report.last_change_deg, 0.01);
  // A clean box's 90° edges do not mix at all (beyond the 50° range cutoff); with the Gaussian's
  // tail alone (cutoff 180°) 10 iterations tilted the triangles along them by 0.75°.
  options.iterations = 10;
  EXPECT_LT(MeanErrorDeg(FilteredTriangleNormals(clean.mesh, options), clean, true), 1e-3);
  options.range_cutoff_deg = 180.0;
  const double tail = MeanErrorDeg(FilteredTriangleNormals(clean.mesh, options), clean, true);
  EXPECT_GT(tail, 0.3);
  EXPECT_LT(tail, 1.0);
  options.range_cutoff_deg = 0.0;
  EXPECT_THROW(FilteredTriangleNormals(clean.mesh, options), Error);
  options.range_cutoff_deg = 50.0;
  options.iterations = -1;
  EXPECT_THROW(FilteredTriangleNormals(clean.mesh, options), Error);
  options.iterations = 1;
  options.range_sigma_deg = 0.0;
  EXPECT_THROW(FilteredTriangleNormals(clean.mesh, options), Error);
}

TEST(NormalFilter, DegenerateTrianglesStayFinite) {
  Mesh mesh;
  mesh.vertices.resize(6, 3);
  mesh.vertices << 0, 0, 0, 1, 0, 0, 0, 1, 0, 2, 0, 0, 3, 0, 0, 5, 5, 5;  // vertex 5 unreferenced
  mesh.triangles.resize(4, 3);
  mesh.triangles << 0, 1, 2,  // a real triangle, normal +z
      0, 1, 3,                // collinear: zero area
      1, 1, 2,                // repeated index
      3, 4, 1;                // collinear, touching vertex 1 only
  NormalFilterOptions options;
  options.iterations = 5;
  NormalFilterReport report;
  const Points3f faces = FilteredTriangleNormals(mesh, options, &report);
  EXPECT_TRUE(faces.allFinite());
  EXPECT_EQ(report.degenerate_triangles, 3u);
  EXPECT_NEAR(faces(0, 2), 1.0f, 1e-6f);
  EXPECT_EQ(faces.row(1).norm(), 0.0f);
  const Points3f vertices = VertexNormals(mesh, options);
  EXPECT_TRUE(vertices.allFinite());
  EXPECT_NEAR(vertices(0, 2), 1.0f, 1e-6f);
  EXPECT_EQ(vertices.row(4).norm(), 0.0f);  // only degenerate faces
  EXPECT_EQ(vertices.row(5).norm(), 0.0f);  // unreferenced
  // An all-degenerate mesh: nothing to filter, no spacing, no NaN.
  mesh.triangles.resize(1, 3);
  mesh.triangles << 0, 1, 3;
  EXPECT_TRUE(FilteredTriangleNormals(mesh, options, &report).allFinite());
  EXPECT_EQ(report.spatial_sigma_m, 0.0);
}

}  // namespace
}  // namespace sunshift
