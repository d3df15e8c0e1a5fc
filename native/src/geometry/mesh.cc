#include "geometry/mesh.h"

#include <cmath>
#include <vector>

#include "core/error.h"

namespace sunshift {

void ValidateMesh(const Mesh& mesh, const std::string& source) {
  if (mesh.vertex_count() == 0 || mesh.triangle_count() == 0)
    throw Error(Format(source, ": mesh is empty (", mesh.vertex_count(), " vertices, ",
                       mesh.triangle_count(), " triangles)"));
  for (Eigen::Index i = 0; i < mesh.vertices.rows(); ++i)
    if (!mesh.vertices.row(i).allFinite())
      throw Error(Format(source, ": vertex ", i, " has a non-finite coordinate"));
  const int32_t n = static_cast<int32_t>(mesh.vertex_count());
  for (Eigen::Index f = 0; f < mesh.triangles.rows(); ++f)
    for (int k = 0; k < 3; ++k) {
      const int32_t index = mesh.triangles(f, k);
      if (index < 0 || index >= n)
        throw Error(Format(source, ": face ", f, " refers to vertex ", index, ", but the mesh has ",
                           n, " vertices"));
    }
  if (mesh.colors.rows() != 0 && mesh.colors.rows() != mesh.vertices.rows())
    throw Error(Format(source, ": ", mesh.colors.rows(), " vertex colours for ",
                       mesh.vertices.rows(), " vertices"));
}

Points3f TriangleNormals(const Mesh& mesh) {
  Points3f normals(mesh.triangles.rows(), 3);
  for (Eigen::Index f = 0; f < mesh.triangles.rows(); ++f) {
    const Eigen::Vector3f a = mesh.vertices.row(mesh.triangles(f, 0));
    const Eigen::Vector3f b = mesh.vertices.row(mesh.triangles(f, 1));
    const Eigen::Vector3f c = mesh.vertices.row(mesh.triangles(f, 2));
    const Eigen::Vector3f cross = (b - a).cross(c - a);
    const float length = cross.norm();
    normals.row(f) = length > 1e-20f ? Eigen::Vector3f(cross / length) : Eigen::Vector3f::Zero();
  }
  return normals;
}

MeshStats ComputeMeshStats(const Mesh& mesh) {
  MeshStats stats;
  stats.vertices = mesh.vertex_count();
  stats.triangles = mesh.triangle_count();
  if (stats.vertices > 0) {
    stats.bbox_min = mesh.vertices.colwise().minCoeff().cast<double>().transpose();
    stats.bbox_max = mesh.vertices.colwise().maxCoeff().cast<double>().transpose();
  }
  std::vector<bool> referenced(stats.vertices, false);
  for (Eigen::Index f = 0; f < mesh.triangles.rows(); ++f) {
    const int32_t i0 = mesh.triangles(f, 0), i1 = mesh.triangles(f, 1), i2 = mesh.triangles(f, 2);
    for (int32_t i : {i0, i1, i2})
      if (i >= 0 && static_cast<size_t>(i) < stats.vertices) referenced[i] = true;
    const Eigen::Vector3d a = mesh.vertices.row(i0).cast<double>();
    const Eigen::Vector3d b = mesh.vertices.row(i1).cast<double>();
    const Eigen::Vector3d c = mesh.vertices.row(i2).cast<double>();
    const double area = 0.5 * (b - a).cross(c - a).norm();
    if (i0 == i1 || i1 == i2 || i0 == i2 || !(area > 1e-12))
      ++stats.degenerate_triangles;
    else
      stats.surface_area += area;
  }
  for (bool r : referenced) stats.unreferenced_vertices += r ? 0 : 1;
  return stats;
}

}  // namespace sunshift
