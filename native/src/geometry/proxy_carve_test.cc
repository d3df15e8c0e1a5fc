#include "geometry/proxy_carve.h"

#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <cstring>
#include <map>
#include <limits>
#include <vector>

#include "core/error.h"
#include "geometry/raytracer.h"
#include "geometry/view_maps.h"
#include "testing/look_at.h"
#include "testing/sphere_photos.h"

namespace sunshift {
namespace {

using testing::Join;
using testing::LookAt;
using testing::Sphere;

Mesh Moved(Mesh m, const Eigen::Vector3f& by) {
  m.vertices.rowwise() += by.transpose();
  return m;
}

// An axis-aligned box [lo, hi], each face an n x n grid of quads, outward-facing, welded.
Mesh Box(const Eigen::Vector3d& lo, const Eigen::Vector3d& hi, int n) {
  Mesh mesh;
  std::vector<Eigen::Vector3f> verts;
  std::vector<Eigen::Vector3i> tris;
  std::map<std::array<int, 3>, int> index;  // lattice coordinates on the box's surface -> vertex
  const auto vertex = [&](int i, int j, int k) {
    const std::array<int, 3> key{i, j, k};
    auto it = index.find(key);
    if (it != index.end()) return it->second;
    const Eigen::Vector3d t(double(i) / n, double(j) / n, double(k) / n);
    verts.push_back((lo + t.cwiseProduct(hi - lo)).cast<float>());
    index[key] = static_cast<int>(verts.size()) - 1;
    return static_cast<int>(verts.size()) - 1;
  };
  for (int axis = 0; axis < 3; ++axis)
    for (int side = 0; side < 2; ++side) {
      const int u = (axis + 1) % 3, w = (axis + 2) % 3;
      for (int a = 0; a < n; ++a)
        for (int b = 0; b < n; ++b) {
          int c[4];
          const int du[4] = {0, 1, 1, 0}, dw[4] = {0, 0, 1, 1};
          for (int q = 0; q < 4; ++q) {
            int ijk[3];
            ijk[axis] = side * n;
            ijk[u] = a + du[q];
            ijk[w] = b + dw[q];
            c[q] = vertex(ijk[0], ijk[1], ijk[2]);
          }
          // (u, w) is right-handed with +axis: counter-clockwise seen from +axis for side 1.
          if (side == 1) {
            tris.emplace_back(c[0], c[1], c[2]);
            tris.emplace_back(c[0], c[2], c[3]);
          } else {
            tris.emplace_back(c[0], c[2], c[1]);
            tris.emplace_back(c[0], c[3], c[2]);
          }
        }
    }
  mesh.vertices.resize(static_cast<Eigen::Index>(verts.size()), 3);
  for (size_t i = 0; i < verts.size(); ++i) mesh.vertices.row(static_cast<Eigen::Index>(i)) = verts[i].transpose();
  mesh.triangles.resize(static_cast<Eigen::Index>(tris.size()), 3);
  for (size_t t = 0; t < tris.size(); ++t) mesh.triangles.row(static_cast<Eigen::Index>(t)) = tris[t].transpose();
  return mesh;
}

// The scene of the tests: a ground slab, a too-large sphere blob on a stalk of air above it (the
// proxy's crown) and the true crown, a smaller sphere with the same centre.
struct BlobScene {
  Eigen::Vector3d centre{0.0, 0.0, 1.2};
  double proxy_radius = 0.6, true_radius = 0.3;
  Mesh ground = Box({-3, -3, -0.2}, {3, 3, 0.0}, 24);
  Mesh proxy = Join(ground, Moved(Sphere(proxy_radius, 24, 48), centre.cast<float>()));
  Mesh truth = Join(ground, Moved(Sphere(true_radius, 24, 48), centre.cast<float>()));
  Eigen::Vector3d sun = Eigen::Vector3d(0.35, 0.2, 1.0).normalized();
};

// Per-view evidence from the GT visibility: the sun visibility of the point the truth shows at each
// pixel (as eval's GT images), with the proxy's maps (the pixel's proxy point starts the segment).
SunEvidence ExactEvidence(const BlobScene& s, const Eigen::AlignedBox3d& bounds, const SunEvidenceOptions& options = {},
                          float override_v = -1.0f) {
  const RayTracer proxy_tracer(s.proxy), truth_tracer(s.truth, "truth");
  SunEvidence all;
  for (int k = 0; k < 6; ++k) {
    const double a = 2 * testing::kSpherePi * k / 6;
    const Eigen::Vector3d eye(3.5 * std::cos(a), 3.5 * std::sin(a), 3.0);
    const Camera camera = LookAt(eye, {0, 0, 0.6}, 96, 72, 70);
    const ViewMaps proxy_maps = RenderViewMaps(proxy_tracer, camera);
    const ViewMaps truth_maps = RenderViewMaps(truth_tracer, camera);
    Image v(96, 72, 1, 0.0f);
    std::vector<Eigen::Vector3f> origins;
    std::vector<size_t> pixel;
    for (int y = 0; y < 72; ++y)
      for (int x = 0; x < 96; ++x) {
        const int tri = truth_maps.triangle_id.at(x, y);
        if (tri < 0) continue;
        const float* b = truth_maps.barycentric.pixel(x, y);
        Eigen::Vector3f p = Eigen::Vector3f::Zero();
        for (int c = 0; c < 3; ++c) p += b[c] * s.truth.vertices.row(s.truth.triangles(tri, c)).transpose();
        const float* n = truth_maps.normal_world.pixel(x, y);
        origins.push_back(p + 1e-3f * Eigen::Vector3f(n[0], n[1], n[2]));
        pixel.push_back(static_cast<size_t>(y) * 96 + x);
      }
    const std::vector<uint8_t> blocked = truth_tracer.Occluded(ParallelRays(origins, s.sun.cast<float>()));
    for (size_t i = 0; i < pixel.size(); ++i) v.values()[pixel[i]] = blocked[i] ? 0.0f : 1.0f;
    if (override_v >= 0 || std::isnan(override_v)) std::fill(v.values().begin(), v.values().end(), override_v);
    SunEvidence e = SunFreeSegments(proxy_tracer, camera, proxy_maps, v, Mask(), s.sun, bounds, k, options);
    all.free.insert(all.free.end(), e.free.begin(), e.free.end());
    all.support.insert(all.support.end(), e.support.begin(), e.support.end());
    all.lit_pixels += e.lit_pixels;
    all.shadow_pixels += e.shadow_pixels;
    all.grazing_pixels += e.grazing_pixels;
    all.nonfinite_pixels += e.nonfinite_pixels;
  }
  return all;
}

bool BitIdentical(const Mesh& a, const Mesh& b) {
  return a.vertices.rows() == b.vertices.rows() && a.triangles == b.triangles &&
         std::memcmp(a.vertices.data(), b.vertices.data(), sizeof(float) * a.vertices.size()) == 0;
}

TEST(ProxyCarve, ExactEvidenceShrinksTheBlobTowardTheTrueOneAndKeepsTheTrueOne) {
  const BlobScene s;
  CarveOptions options;
  options.voxel_m = 0.03;
  const SunEvidence e = ExactEvidence(s, CarveBounds(s.proxy, options));
  ASSERT_GT(e.free.size(), 1000u);
  ASSERT_GT(e.support.size(), 50u);
  CarveReport report;
  const Mesh carved = CarveProxy(s.proxy, e.free, e.support, options, &report);
  ASSERT_EQ(carved.triangles, s.proxy.triangles);
  EXPECT_GT(report.moved_vertices, 200u);
  EXPECT_TRUE(report.solve.converged);
  EXPECT_LT(report.solve.residual, 1e-6);
  const Eigen::Index ground_vertices = s.ground.vertices.rows();
  // The blob's vertices: none inside the true crown (a voxel and a sample step of tolerance), and
  // those off the true crown's sun shadow cylinder moved well in. Where the sun sees the true crown
  // (the cylinder along the sun through it), a sun ray cannot tell the blob from the crown: those stay.
  double before = 0, after = 0;
  int off_cylinder = 0, moved_in = 0;
  for (Eigen::Index v = ground_vertices; v < carved.vertices.rows(); ++v) {
    const Eigen::Vector3d p0 = s.proxy.vertices.row(v).cast<double>().transpose();
    const Eigen::Vector3d p = carved.vertices.row(v).cast<double>().transpose();
    ASSERT_TRUE(p.allFinite());
    EXPECT_GE((p - s.centre).norm(), s.true_radius - 1.5 * report.voxel_m) << "vertex " << v;
    before += (p0 - s.centre).norm();
    after += (p - s.centre).norm();
    const Eigen::Vector3d rel = p0 - s.centre;
    const double off_axis = (rel - rel.dot(s.sun) * s.sun).norm();
    if (off_axis > s.true_radius + 0.1 && rel.z() < 0.3) {  // off the cylinder, and seen from below by the ground
      ++off_cylinder;
      moved_in += (p0 - s.centre).norm() - (p - s.centre).norm() > 0.08;
    }
  }
  const double count = static_cast<double>(carved.vertices.rows() - ground_vertices);
  EXPECT_LT(after / count, before / count - 0.05);  // the blob's mean radius shrank by > 5 cm
  ASSERT_GT(off_cylinder, 50);
  EXPECT_GT(moved_in, off_cylinder * 6 / 10) << moved_in << " of " << off_cylinder;
  // The ground (lit or shadowed) never moves: the points just inside it are not crossed by sun rays.
  for (Eigen::Index v = 0; v < ground_vertices; ++v)
    EXPECT_EQ(carved.vertices.row(v), s.proxy.vertices.row(v)) << "ground vertex " << v;
}

TEST(ProxyCarve, SupportOutweighingTheFreeEvidenceProtectsTheMaterial) {
  const Mesh cube = Box({-0.5, -0.5, 0.5}, {0.5, 0.5, 1.5}, 8);
  // Vertical rays through the cube's middle column, from below to above.
  FreeSegments free, support;
  for (double x = -0.45; x <= 0.45; x += 0.02)
    for (double y = -0.45; y <= 0.45; y += 0.02) free.push_back({{x, y, 0.0}, {x, y, 3.0}, 1.0f, 0});
  CarveOptions options;
  options.voxel_m = 0.05;
  options.min_free = 1.0;
  CarveReport unprotected;
  const Mesh carved = CarveProxy(cube, free, {}, options, &unprotected);
  EXPECT_GT(unprotected.moved_vertices, 20u);
  // The same rays, each met by three shadowed rays' support over the whole cube: nothing moves.
  for (const FreeSegment& f : free)
    for (int k = 0; k < 3; ++k) support.push_back({{f.from.x(), f.from.y(), 0.4}, {f.from.x(), f.from.y(), 1.6}, 1.0f, 1});
  CarveReport held;
  const Mesh kept = CarveProxy(cube, free, support, options, &held);
  EXPECT_EQ(held.moved_vertices, 0u);
  EXPECT_GT(held.protected_voxels, 0u);
  EXPECT_TRUE(BitIdentical(kept, cube));
  // A support ratio of 0 ignores the support.
  options.support_ratio = 0.0;
  CarveReport ignored;
  CarveProxy(cube, free, support, options, &ignored);
  EXPECT_EQ(ignored.moved_vertices, unprotected.moved_vertices);
}

TEST(ProxyCarve, EmptyEvidenceLeavesTheMeshBitIdentical) {
  const BlobScene s;
  CarveReport report;
  EXPECT_TRUE(BitIdentical(CarveProxy(s.proxy, {}, {}, {}, &report), s.proxy));
  EXPECT_EQ(report.moved_vertices, 0u);
  // Support alone is no free evidence either; nor are segments of weight 0 or with non-finite ends.
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const FreeSegments junk = {{{0, 0, 0}, {0, 0, 3}, 0.0f, 0},
                             {{nan, 0, 0}, {0, 0, 3}, 1.0f, 0},
                             {{0, 0, 0}, {0, 0, std::numeric_limits<double>::infinity()}, 1.0f, 0},
                             {{0, 0, 0}, {0, 0, 3}, std::numeric_limits<float>::quiet_NaN(), 0}};
  const Mesh out = CarveProxy(s.proxy, junk, {{{0, 0, 0}, {0, 0, 3}, 1.0f, 0}}, {}, &report);
  EXPECT_TRUE(BitIdentical(out, s.proxy));
  EXPECT_EQ(report.rejected_segments, 4u);
  EXPECT_EQ(report.evidence_segments, 0u);
}

TEST(ProxyCarve, AViewWithNoLitPixelGivesNoFreeSegments) {
  const BlobScene s;
  const Eigen::AlignedBox3d bounds = CarveBounds(s.proxy);
  const SunEvidence dark = ExactEvidence(s, bounds, {}, 0.0f);
  EXPECT_EQ(dark.free.size(), 0u);
  EXPECT_EQ(dark.lit_pixels, 0u);
  EXPECT_GT(dark.shadow_pixels, 0u);
  EXPECT_TRUE(BitIdentical(CarveProxy(s.proxy, dark.free, dark.support), s.proxy));
}

TEST(ProxyCarve, NonFiniteVisibilityIsSkippedAndCounted) {
  const BlobScene s;
  const SunEvidence e = ExactEvidence(s, CarveBounds(s.proxy), {}, std::numeric_limits<float>::quiet_NaN());
  EXPECT_EQ(e.free.size() + e.support.size(), 0u);
  EXPECT_GT(e.nonfinite_pixels, 1000u);
}

TEST(ProxyCarve, GrazingSunGivesNoEvidenceFromTheGround) {
  BlobScene s;
  s.sun = Eigen::Vector3d(1.0, 0.0, 0.05).normalized();  // 2.9° above the horizon: n·s = 0.05 on the ground
  CarveOptions options;
  const SunEvidence e = ExactEvidence(s, CarveBounds(s.proxy, options));
  EXPECT_GT(e.grazing_pixels, 1000u);
  for (const FreeSegment& f : e.free) EXPECT_GT(f.from.z(), 0.05) << "a ground pixel gave a grazing segment";
  CarveReport report;
  const Mesh carved = CarveProxy(s.proxy, e.free, e.support, options, &report);
  for (Eigen::Index v = 0; v < s.ground.vertices.rows(); ++v)
    EXPECT_EQ(carved.vertices.row(v), s.proxy.vertices.row(v));
  EXPECT_TRUE(carved.vertices.allFinite());
}

TEST(ProxyCarve, AThinSlabCrossedRightThroughCollapsesOntoItsMiddleNotThrough) {
  // A 4 cm slab floating at z = 1, every part of it crossed by free rays.
  const Mesh slab = Box({-0.5, -0.5, 0.98}, {0.5, 0.5, 1.02}, 10);
  FreeSegments free;
  for (double x = -0.6; x <= 0.6; x += 0.005)
    for (double y = -0.6; y <= 0.6; y += 0.005) free.push_back({{x, y, 0.5}, {x, y, 1.5}, 1.0f, 0});
  CarveOptions options;
  options.voxel_m = 0.01;
  options.min_free = 1.0;
  options.max_offset_m = 1.0;  // the side faces' half thickness (0.5 m) caps them, not this
  CarveReport report;
  const Mesh carved = CarveProxy(slab, free, {}, options, &report);
  EXPECT_GT(report.capped_by_thickness, 50u);
  EXPECT_EQ(report.capped_by_max, 0u);
  for (Eigen::Index v = 0; v < slab.vertices.rows(); ++v) {
    const float z0 = slab.vertices(v, 2), z = carved.vertices(v, 2);
    ASSERT_TRUE(std::isfinite(z));
    // Top vertices move down, bottom ones up, none past the middle.
    if (z0 > 1.01f) {
      EXPECT_GE(z, 1.0f - 1e-4f) << v;
    }
    if (z0 < 0.99f) {
      EXPECT_LE(z, 1.0f + 1e-4f) << v;
    }
  }
  // With a cap below half the thickness, the cap holds.
  options.max_offset_m = 0.01;
  CarveReport capped;
  const Mesh held = CarveProxy(slab, free, {}, options, &capped);
  EXPECT_GT(capped.capped_by_max, 50u);
  EXPECT_LE(capped.max_offset_m, 0.01 + 1e-9);
  EXPECT_LE((held.vertices - slab.vertices).rowwise().norm().maxCoeff(), 0.01f + 1e-5f);
}

TEST(ProxyCarve, BadInputIsAClearError) {
  const BlobScene s;
  CarveOptions bad;
  bad.voxel_m = 0;
  EXPECT_THROW(CarveProxy(s.proxy, {}, {}, bad), Error);
  bad = CarveOptions();
  bad.max_offset_m = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(CarveProxy(s.proxy, {}, {}, bad), Error);
  Mesh broken = s.proxy;
  broken.vertices(0, 0) = std::numeric_limits<float>::infinity();
  EXPECT_THROW(CarveProxy(broken, {}, {}), Error);
  const RayTracer tracer(s.proxy);
  const Camera camera = LookAt({3, 0, 3}, {0, 0, 0.6}, 32, 24, 30);
  const ViewMaps maps = RenderViewMaps(tracer, camera);
  EXPECT_THROW(SunFreeSegments(tracer, camera, maps, Image(16, 24, 1), Mask(), s.sun, CarveBounds(s.proxy), 0), Error);
  EXPECT_THROW(
      SunFreeSegments(tracer, camera, maps, Image(32, 24, 1), Mask(), Eigen::Vector3d::Zero(), CarveBounds(s.proxy), 0),
      Error);
}

}  // namespace
}  // namespace sunshift
