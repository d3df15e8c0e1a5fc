// The proxy: an indexed triangle mesh in world coordinates (metres, Z up unless scene.json says).
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <string>

namespace sunshift {

// Row-major N x 3 so that a numpy (N, 3) array and an Embree vertex buffer share the layout.
using Points3f = Eigen::Matrix<float, Eigen::Dynamic, 3, Eigen::RowMajor>;
using Triangles = Eigen::Matrix<int32_t, Eigen::Dynamic, 3, Eigen::RowMajor>;

struct Mesh {
  Points3f vertices;      // world position per vertex
  Triangles triangles;    // vertex indices, counter-clockwise seen from the front
  Points3f colors;        // optional linear RGB per vertex in [0, 1]; 0 rows when absent

  size_t vertex_count() const { return static_cast<size_t>(vertices.rows()); }
  size_t triangle_count() const { return static_cast<size_t>(triangles.rows()); }
};

struct MeshStats {
  size_t vertices = 0;
  size_t triangles = 0;
  size_t degenerate_triangles = 0;  // area below 1e-12 m^2 or repeated vertex index
  size_t unreferenced_vertices = 0;
  double surface_area = 0.0;        // m^2, non-degenerate triangles
  Eigen::Vector3d bbox_min = Eigen::Vector3d::Zero();
  Eigen::Vector3d bbox_max = Eigen::Vector3d::Zero();
};

MeshStats ComputeMeshStats(const Mesh& mesh);

// Throws Error (prefixed with `source`, e.g. the file name) unless the mesh has at least one
// triangle, only finite vertices and only in-range indices.
void ValidateMesh(const Mesh& mesh, const std::string& source);

// Unit geometric normal per triangle, (v1 - v0) x (v2 - v0) normalised; zero for degenerate ones.
Points3f TriangleNormals(const Mesh& mesh);

}  // namespace sunshift
