// Ray casting against the proxy through Embree 3: batched closest-hit and any-hit queries,
// parallel over all cores (TBB). Results do not depend on the thread count.
#pragma once

#include <cstdint>
#include <limits>
#include <memory>
#include <string>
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

// Rays from `origins[i]`, or from `origins[indices[i]]` when `indices` is given, all along one
// `direction`: the shadow rays towards a sun.
RayBatch ParallelRays(const std::vector<Eigen::Vector3f>& origins, const Eigen::Vector3f& direction);
RayBatch ParallelRays(const std::vector<Eigen::Vector3f>& origins, const std::vector<size_t>& indices,
                      const Eigen::Vector3f& direction);

// Up to 16 rays that share one direction, from neighbouring pixels (a 4x4 tile): Embree traces
// such a coherent packet at about 4x the single-ray rate (TOOLCHAIN.md). For callers that choose
// their rays pixel by pixel (the relight visibility) rather than as one batch.
struct RayPacket16 {
  static constexpr int kSize = 16;
  alignas(64) float org_x[kSize];
  alignas(64) float org_y[kSize];
  alignas(64) float org_z[kSize];
  alignas(64) int valid[kSize];  // -1: trace ray k, 0: ignore it
};

struct HitBatch {
  std::vector<float> t;           // hit distance, +inf on a miss
  std::vector<int32_t> triangle;  // triangle index, -1 on a miss
  Points3f barycentric;           // (1-u-v, u, v) weights of the triangle's vertices 0, 1, 2
};

class RayTracer {
 public:
  // Builds the BVH (Embree's HIGH quality: tracing dominates build time in every stage). Throws
  // Error naming `what` for an empty or invalid mesh.
  explicit RayTracer(const Mesh& mesh, const std::string& what = "proxy");
  ~RayTracer();
  RayTracer(const RayTracer&) = delete;
  RayTracer& operator=(const RayTracer&) = delete;

  HitBatch Intersect(const RayBatch& rays) const;
  // 1 where something blocks the ray within (t_near, t_far), else 0.
  std::vector<uint8_t> Occluded(const RayBatch& rays) const;
  // Bit k set where ray k of the packet is valid and blocked within (t_near, t_far) along the unit
  // `direction`. Thread-safe; it does not check the device for errors per packet: call
  // ThrowIfDeviceError() after a batch of packets.
  uint32_t OccludedPacket(const RayPacket16& packet, const Eigen::Vector3f& direction, float t_near = 0.0f,
                          float t_far = std::numeric_limits<float>::infinity()) const;
  void ThrowIfDeviceError() const;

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
