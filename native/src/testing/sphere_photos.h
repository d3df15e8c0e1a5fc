// Test helper: a welded UV sphere and tiny rendered photos of it (position-dependent albedo under
// view-independent shading, a direction-dependent background), for the proxy-refinement tests.
#pragma once

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "geometry/camera.h"
#include "geometry/mesh.h"
#include "geometry/raytracer.h"
#include "geometry/view_maps.h"
#include "io/scene.h"
#include "testing/look_at.h"

namespace sunshift::testing {

inline constexpr double kSpherePi = 3.14159265358979323846;

// `b` appended to `a` (b's vertex indices shifted): one mesh of both.
inline Mesh Join(const Mesh& a, const Mesh& b) {
  Mesh out;
  out.vertices.resize(a.vertices.rows() + b.vertices.rows(), 3);
  out.vertices << a.vertices, b.vertices;
  out.triangles.resize(a.triangles.rows() + b.triangles.rows(), 3);
  out.triangles << a.triangles, (b.triangles.array() + static_cast<int32_t>(a.vertices.rows())).matrix();
  return out;
}

// A welded UV sphere of `radius` about the origin (counter-clockwise seen from outside).
inline Mesh Sphere(double radius, int rings = 20, int segments = 40) {
  Mesh mesh;
  const int n = 2 + (rings - 1) * segments;
  mesh.vertices.resize(n, 3);
  mesh.vertices.row(0) << 0, 0, static_cast<float>(radius);
  mesh.vertices.row(n - 1) << 0, 0, static_cast<float>(-radius);
  for (int i = 1; i < rings; ++i)
    for (int j = 0; j < segments; ++j) {
      const double theta = kSpherePi * i / rings, phi = 2 * kSpherePi * j / segments;
      mesh.vertices.row(1 + (i - 1) * segments + j) << static_cast<float>(radius * std::sin(theta) * std::cos(phi)),
          static_cast<float>(radius * std::sin(theta) * std::sin(phi)), static_cast<float>(radius * std::cos(theta));
    }
  std::vector<Eigen::Vector3i> tris;
  auto ring = [&](int i, int j) { return 1 + (i - 1) * segments + (j % segments); };
  for (int j = 0; j < segments; ++j) {
    tris.emplace_back(0, ring(1, j), ring(1, j + 1));
    tris.emplace_back(n - 1, ring(rings - 1, j + 1), ring(rings - 1, j));
    for (int i = 1; i + 1 < rings; ++i) {
      tris.emplace_back(ring(i, j), ring(i + 1, j), ring(i + 1, j + 1));
      tris.emplace_back(ring(i, j), ring(i + 1, j + 1), ring(i, j + 1));
    }
  }
  mesh.triangles.resize(static_cast<Eigen::Index>(tris.size()), 3);
  for (size_t t = 0; t < tris.size(); ++t) mesh.triangles.row(static_cast<Eigen::Index>(t)) = tris[t].transpose();
  return mesh;
}

inline Camera LookAtOrigin(const Eigen::Vector3d& eye, int w, int h, double f) {
  return LookAt(eye, Eigen::Vector3d::Zero(), w, h, f);
}

// Photos of the true sphere: a position-dependent albedo under view-independent (Lambertian)
// shading, so a surface point has one colour in every view; the background varies with the ray
// direction, so a point off the surface sees different colours in different views.
inline std::vector<View> Photos(const Mesh& truth, int count) {
  const RayTracer tracer(truth, "truth");
  std::vector<View> views;
  for (int k = 0; k < count; ++k) {
    const double a = 2 * kSpherePi * k / count;
    const Eigen::Vector3d eye(4.0 * std::cos(a), 4.0 * std::sin(a), k % 2 ? 1.0 : -0.5);
    View view{"view_" + std::to_string(k), "", LookAtOrigin(eye, 96, 72, 90.0), {}};
    const ViewMaps maps = RenderViewMaps(tracer, view.camera);
    view.image.rgb.Resize(96, 72, 3);
    view.image.valid.Resize(96, 72, 1, 1);
    for (int y = 0; y < 72; ++y)
      for (int x = 0; x < 96; ++x) {
        const int tri = maps.triangle_id.at(x, y);
        Eigen::Vector3d colour;
        if (tri >= 0) {
          Eigen::Vector3d p = Eigen::Vector3d::Zero();
          for (int c = 0; c < 3; ++c)
            p += maps.barycentric.at(x, y, c) * truth.vertices.row(truth.triangles(tri, c)).cast<double>().transpose();
          const double albedo = 0.5 + 0.3 * std::sin(25 * p.x()) * std::sin(25 * p.y() + 1.0) * std::cos(20 * p.z());
          const double shading = 0.4 + 0.6 * std::max(0.0, p.normalized().dot(Eigen::Vector3d(0.3, 0.2, 0.9).normalized()));
          colour = albedo * shading * Eigen::Vector3d(1.0, 0.9, 0.8);
        } else {
          const Eigen::Vector3d d = *view.camera.WorldRayFromImage({x + 0.5, y + 0.5});
          colour = Eigen::Vector3d(0.2, 0.3, 0.5) * (1.0 + 0.8 * std::sin(40 * d.x() + 30 * d.y()));
        }
        for (int c = 0; c < 3; ++c) view.image.rgb.at(x, y, c) = static_cast<float>(colour[c]);
      }
    views.push_back(std::move(view));
  }
  return views;
}

}  // namespace sunshift::testing
