// Ray casting against the proxy through Embree 3: batched closest-hit and any-hit queries,
// parallel over all cores (TBB). Results do not depend on the thread count.
#pragma once

#include <cstdint>
#include <limits>
#include <memory>
#include <vector>

#include "geometry/mesh.h"

namespace sunshift {

// A batch of rays: row i of `origins` and `directions` (directions need not be unit length;
// t is measured in units of the direction's length).
struct RayBatch {
  Points3f origins;
  Points3f directions;
  float t_near = 0.0f;
  float t_far = std::numeric_limits<float>::infinity();
};

struct HitBatch {
  std::vector<float> t;           // hit distance, +inf on a miss
  std::vector<int32_t> triangle;  // triangle index, -1 on a miss
  Points3f barycentric;           // (1-u-v, u, v) weights of the triangle's vertices 0, 1, 2
};

class RayTracer {
 public:
  // Builds the BVH (Embree's HIGH quality: tracing dominates build time in every stage).
  explicit RayTracer(const Mesh& mesh);
  ~RayTracer();
  RayTracer(const RayTracer&) = delete;
  RayTracer& operator=(const RayTracer&) = delete;

  HitBatch Intersect(const RayBatch& rays) const;
  // 1 where something blocks the ray within (t_near, t_far), else 0.
  std::vector<uint8_t> Occluded(const RayBatch& rays) const;

  const Mesh& mesh() const { return mesh_; }
  // Unit geometric normal per triangle, as TriangleNormals(mesh).
  const Points3f& triangle_normals() const { return triangle_normals_; }

 private:
  struct Embree;
  Mesh mesh_;
  Points3f triangle_normals_;
  std::unique_ptr<Embree> embree_;
};

}  // namespace sunshift
