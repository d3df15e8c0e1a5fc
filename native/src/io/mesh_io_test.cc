#include "io/mesh_io.h"

#include <gtest/gtest.h>

#include <cstring>

#include "core/error.h"
#include "testing/temp_dir.h"

namespace sunshift {
namespace {

constexpr const char* kAsciiQuad =
    "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\n"
    "property uchar red\nproperty uchar green\nproperty uchar blue\n"
    "element face 1\nproperty list uchar int vertex_indices\nend_header\n"
    "0 0 0 255 0 0\n1 0 0 0 255 0\n1 1 0 0 0 255\n0 1 0 255 255 255\n4 0 1 2 3\n";

std::string BinaryPly(const std::vector<float>& xyz, const std::vector<int32_t>& faces) {
  std::string s = "ply\nformat binary_little_endian 1.0\nelement vertex " + std::to_string(xyz.size() / 3) +
                  "\nproperty float x\nproperty float y\nproperty float z\nelement face " +
                  std::to_string(faces.size() / 3) + "\nproperty list uchar int vertex_indices\nend_header\n";
  s.append(reinterpret_cast<const char*>(xyz.data()), xyz.size() * 4);
  for (size_t f = 0; f < faces.size(); f += 3) {
    s.push_back(3);
    s.append(reinterpret_cast<const char*>(&faces[f]), 12);
  }
  return s;
}

TEST(MeshIo, ReadsAsciiPlyWithColoursAndTriangulatesQuads) {
  testing::TempDir dir;
  const Mesh mesh = ReadMesh(dir.Write("quad.ply", kAsciiQuad));
  ASSERT_EQ(mesh.vertex_count(), 4u);
  ASSERT_EQ(mesh.triangle_count(), 2u);
  EXPECT_FLOAT_EQ(mesh.vertices(2, 0), 1.0f);
  EXPECT_FLOAT_EQ(mesh.vertices(2, 1), 1.0f);
  ASSERT_EQ(mesh.colors.rows(), 4);
  EXPECT_NEAR(mesh.colors(0, 0), 1.0f, 1e-6);
  EXPECT_NEAR(mesh.colors(1, 1), 1.0f, 1e-6);
  EXPECT_NEAR(mesh.colors(1, 0), 0.0f, 1e-6);
  const MeshStats stats = ComputeMeshStats(mesh);
  EXPECT_NEAR(stats.surface_area, 1.0, 1e-9);
  EXPECT_EQ(stats.degenerate_triangles, 0u);
}

TEST(MeshIo, ReadsBinaryPlyKeepingVertexOrder) {
  testing::TempDir dir;
  // Vertex 3 is listed first in the faces: a loader that re-indexes would move it.
  const std::vector<float> xyz = {0, 0, 0, 2, 0, 0, 0, 2, 0, 5, 5, 1};
  const Mesh mesh = ReadMesh(dir.Write("b.ply", BinaryPly(xyz, {3, 1, 2, 0, 1, 2})));
  ASSERT_EQ(mesh.vertex_count(), 4u);
  for (int i = 0; i < 4; ++i)
    for (int c = 0; c < 3; ++c) EXPECT_FLOAT_EQ(mesh.vertices(i, c), xyz[i * 3 + c]);
  EXPECT_EQ(mesh.triangles(0, 0), 3);
  EXPECT_EQ(mesh.triangles(1, 0), 0);
}

TEST(MeshIo, ReadsObj) {
  testing::TempDir dir;
  const Mesh mesh = ReadMesh(dir.Write("m.obj", "# quad\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvn 0 0 1\nf 1//1 2//1 3//1 4//1\n"));
  EXPECT_EQ(mesh.vertex_count(), 4u);  // corners shared again after Assimp's per-corner unrolling
  EXPECT_EQ(mesh.triangle_count(), 2u);
  EXPECT_NEAR(ComputeMeshStats(mesh).surface_area, 1.0, 1e-9);
}

TEST(MeshIo, WritePlyRoundTrip) {
  testing::TempDir dir;
  const Mesh mesh = ReadMesh(dir.Write("quad.ply", kAsciiQuad));
  WritePly(dir.File("out/copy.ply"), mesh);
  const Mesh again = ReadMesh(dir.File("out/copy.ply"));
  EXPECT_EQ(again.vertices, mesh.vertices);
  EXPECT_EQ(again.triangles, mesh.triangles);
  EXPECT_LT((again.colors - mesh.colors).cwiseAbs().maxCoeff(), 1.0f / 255.0f);
}

std::string ErrorOf(const std::string& name, const std::string& content) {
  testing::TempDir dir;
  try {
    ReadMesh(dir.Write(name, content));
  } catch (const Error& e) {
    return e.what();
  }
  return "no error";
}

TEST(MeshIo, BrokenFilesGiveErrorsNamingTheFile) {
  const std::vector<float> tri = {0, 0, 0, 1, 0, 0, 0, 1, 0};
  EXPECT_NE(ErrorOf("oob.ply", BinaryPly(tri, {0, 1, 7})).find("oob.ply"), std::string::npos);
  EXPECT_NE(ErrorOf("nan.ply", BinaryPly({0, 0, 0, NAN, 0, 0, 0, 1, 0}, {0, 1, 2})).find("vertex 1 has a non-finite coordinate"), std::string::npos);
  EXPECT_NE(ErrorOf("empty.ply", BinaryPly({}, {})).find("empty.ply"), std::string::npos);
  std::string truncated = BinaryPly(tri, {0, 1, 2});
  truncated.resize(truncated.size() - 20);
  EXPECT_NE(ErrorOf("trunc.ply", truncated).find("trunc.ply"), std::string::npos);
  EXPECT_NE(ErrorOf("junk.ply", "this is not a mesh").find("junk.ply"), std::string::npos);
  std::string twice = BinaryPly(tri, {0, 1, 2});
  twice.replace(twice.find("element vertex 3"), 16, "element vertex 3\nproperty float x\nelement vertex 3");
  EXPECT_NE(ErrorOf("twice.ply", twice).find("a second 'vertex' element"), std::string::npos);
  EXPECT_NE(ErrorOf("m.stl", "solid").find("unsupported mesh format '.stl'"), std::string::npos);
  EXPECT_NE(ErrorOf("bad.obj", "v 0 0 0\nf 1 2 3\n").find("bad.obj"), std::string::npos);
  try {
    ReadMesh("/nonexistent/proxy.ply");
    ADD_FAILURE();
  } catch (const Error& e) {
    EXPECT_STREQ(e.what(), "/nonexistent/proxy.ply: mesh file not found");
  }
}

TEST(MeshIo, CountsDegenerateTriangles) {
  testing::TempDir dir;
  const std::vector<float> xyz = {0, 0, 0, 1, 0, 0, 0, 1, 0, 2, 0, 0};
  const Mesh mesh = ReadMesh(dir.Write("d.ply", BinaryPly(xyz, {0, 1, 2, 0, 1, 3, 1, 1, 2})));
  const MeshStats stats = ComputeMeshStats(mesh);
  EXPECT_EQ(stats.triangles, 3u);
  EXPECT_EQ(stats.degenerate_triangles, 2u);  // collinear 0-1-3, repeated index 1-1-2
  EXPECT_NEAR(stats.surface_area, 0.5, 1e-9);
}

// Assimp would reserve ~24 GB for this header before noticing the data is not there.
TEST(MeshIo, RefusesHeaderCountsTheFileCannotHold) {
  testing::TempDir dir;
  std::string ply = BinaryPly({0, 0, 0, 1, 0, 0, 0, 1, 0}, {0, 1, 2});
  EXPECT_EQ(ReadMesh(dir.Write("ok.ply", ply)).vertex_count(), 3u);
  const std::string huge = dir.Write("huge.ply", std::string(ply).replace(ply.find("vertex 3"), 8, "vertex 2000000000"));
  try {
    ReadMesh(huge);
    ADD_FAILURE();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(huge + ": PLY header declares 2000000000 vertex elements"),
              std::string::npos) << e.what();
  }
  std::string faces = kAsciiQuad, count = kAsciiQuad;
  EXPECT_THROW(ReadMesh(dir.Write("faces.ply", faces.replace(faces.find("face 1"), 6, "face 99"))), Error);
  const std::string bad_count = dir.Write("nan.ply", count.replace(count.find("vertex 4"), 8, "vertex x"));
  EXPECT_THROW(ReadMesh(bad_count), Error);
}

}  // namespace
}  // namespace sunshift
