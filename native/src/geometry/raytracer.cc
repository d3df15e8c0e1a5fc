#include "geometry/raytracer.h"

#include <embree3/rtcore.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <limits>
#include <mutex>
#include <string>

#include "core/error.h"

namespace sunshift {
namespace {

// Rays per rtcIntersect1M call: streams let Embree trace packets internally (TOOLCHAIN.md measured
// ~4x the single-ray rate) while keeping the per-task stack buffer small.
constexpr size_t kStreamSize = 256;

struct DeviceErrors {
  std::mutex mutex;
  std::string first;
};

void OnDeviceError(void* user, RTCError code, const char* message) {
  auto* errors = static_cast<DeviceErrors*>(user);
  std::lock_guard<std::mutex> lock(errors->mutex);
  if (errors->first.empty())
    errors->first = Format("Embree error ", static_cast<int>(code), ": ", message ? message : "");
}

void CheckBatch(const RayBatch& rays) {
  if (rays.origins.rows() != rays.directions.rows())
    throw Error(Format("ray batch has ", rays.origins.rows(), " origins but ",
                       rays.directions.rows(), " directions"));
  if (!(rays.t_near >= 0.0f) || !(rays.t_far >= rays.t_near))
    throw Error(Format("ray batch needs 0 <= t_near <= t_far, got ", rays.t_near, ", ", rays.t_far));
}

void FillRay(const RayBatch& rays, size_t i, RTCRay& ray) {
  ray.org_x = rays.origins(i, 0);
  ray.org_y = rays.origins(i, 1);
  ray.org_z = rays.origins(i, 2);
  ray.dir_x = rays.directions(i, 0);
  ray.dir_y = rays.directions(i, 1);
  ray.dir_z = rays.directions(i, 2);
  ray.tnear = rays.t_near;
  ray.tfar = rays.t_far;
  ray.time = 0.0f;
  ray.mask = 0xFFFFFFFFu;
  ray.id = static_cast<unsigned>(i);
  ray.flags = 0;
}

}  // namespace

struct RayTracer::Embree {
  RTCDevice device = nullptr;
  RTCScene scene = nullptr;
  DeviceErrors errors;

  ~Embree() {
    if (scene) rtcReleaseScene(scene);
    if (device) rtcReleaseDevice(device);
  }

  void ThrowIfError() {
    std::lock_guard<std::mutex> lock(errors.mutex);
    if (!errors.first.empty()) throw Error(errors.first);
  }
};

RayBatch ParallelRays(const std::vector<Eigen::Vector3f>& origins, const std::vector<size_t>& indices,
                      const Eigen::Vector3f& direction) {
  RayBatch rays;
  rays.origins.resize(static_cast<Eigen::Index>(indices.size()), 3);
  rays.directions.resize(rays.origins.rows(), 3);
  for (size_t i = 0; i < indices.size(); ++i) {
    rays.origins.row(static_cast<Eigen::Index>(i)) = origins[indices[i]].transpose();
    rays.directions.row(static_cast<Eigen::Index>(i)) = direction.transpose();
  }
  return rays;
}

RayBatch ParallelRays(const std::vector<Eigen::Vector3f>& origins, const Eigen::Vector3f& direction) {
  std::vector<size_t> all(origins.size());
  for (size_t i = 0; i < all.size(); ++i) all[i] = i;
  return ParallelRays(origins, all, direction);
}

RayTracer::RayTracer(const Mesh& mesh, const std::string& what)
    : mesh_(mesh), triangle_normals_(TriangleNormals(mesh)), embree_(std::make_unique<Embree>()) {
  ValidateMesh(mesh_, what);
  embree_->device = rtcNewDevice(nullptr);
  if (!embree_->device) throw Error("cannot create an Embree device (unsupported CPU?)");
  rtcSetDeviceErrorFunction(embree_->device, OnDeviceError, &embree_->errors);
  embree_->scene = rtcNewScene(embree_->device);
  rtcSetSceneBuildQuality(embree_->scene, RTC_BUILD_QUALITY_HIGH);
  rtcSetSceneFlags(embree_->scene, RTC_SCENE_FLAG_ROBUST);

  RTCGeometry geometry = rtcNewGeometry(embree_->device, RTC_GEOMETRY_TYPE_TRIANGLE);
  // Embree reads vertex buffers with 16-byte loads: rtcSetNewGeometryBuffer pads correctly.
  auto* vertices = static_cast<float*>(rtcSetNewGeometryBuffer(
      geometry, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, 3 * sizeof(float), mesh_.vertex_count()));
  auto* indices = static_cast<uint32_t*>(rtcSetNewGeometryBuffer(
      geometry, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, 3 * sizeof(uint32_t), mesh_.triangle_count()));
  if (!vertices || !indices) {
    rtcReleaseGeometry(geometry);
    embree_->ThrowIfError();
    throw Error(Format("Embree could not allocate the ", what, " buffers"));
  }
  std::copy(mesh_.vertices.data(), mesh_.vertices.data() + mesh_.vertices.size(), vertices);
  for (Eigen::Index i = 0; i < mesh_.triangles.size(); ++i)
    indices[i] = static_cast<uint32_t>(mesh_.triangles.data()[i]);
  rtcCommitGeometry(geometry);
  rtcAttachGeometry(embree_->scene, geometry);
  rtcReleaseGeometry(geometry);
  rtcCommitScene(embree_->scene);
  embree_->ThrowIfError();
}

RayTracer::~RayTracer() = default;

HitBatch RayTracer::Intersect(const RayBatch& rays) const {
  CheckBatch(rays);
  const size_t n = static_cast<size_t>(rays.origins.rows());
  HitBatch hits;
  hits.t.assign(n, std::numeric_limits<float>::infinity());
  hits.triangle.assign(n, -1);
  hits.barycentric = Points3f::Zero(static_cast<Eigen::Index>(n), 3);
  tbb::parallel_for(tbb::blocked_range<size_t>(0, n, kStreamSize), [&](const tbb::blocked_range<size_t>& r) {
    RTCRayHit stream[kStreamSize];
    for (size_t begin = r.begin(); begin < r.end(); begin += kStreamSize) {
      const size_t count = std::min(kStreamSize, r.end() - begin);
      for (size_t k = 0; k < count; ++k) {
        FillRay(rays, begin + k, stream[k].ray);
        stream[k].hit.geomID = RTC_INVALID_GEOMETRY_ID;
        stream[k].hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
      }
      RTCIntersectContext context;
      rtcInitIntersectContext(&context);
      rtcIntersect1M(embree_->scene, &context, stream, static_cast<unsigned>(count), sizeof(RTCRayHit));
      for (size_t k = 0; k < count; ++k) {
        const RTCRayHit& h = stream[k];
        if (h.hit.geomID == RTC_INVALID_GEOMETRY_ID) continue;
        const size_t i = begin + k;
        hits.t[i] = h.ray.tfar;
        hits.triangle[i] = static_cast<int32_t>(h.hit.primID);
        hits.barycentric.row(static_cast<Eigen::Index>(i)) << 1.0f - h.hit.u - h.hit.v, h.hit.u, h.hit.v;
      }
    }
  });
  embree_->ThrowIfError();
  return hits;
}

uint32_t RayTracer::OccludedPacket(const RayPacket16& packet, const Eigen::Vector3f& direction, float t_near,
                                   float t_far) const {
  RTCRay16 rays;
  for (int k = 0; k < RayPacket16::kSize; ++k) {
    rays.org_x[k] = packet.org_x[k];
    rays.org_y[k] = packet.org_y[k];
    rays.org_z[k] = packet.org_z[k];
    rays.dir_x[k] = direction.x();
    rays.dir_y[k] = direction.y();
    rays.dir_z[k] = direction.z();
    rays.tnear[k] = t_near;
    rays.tfar[k] = t_far;
    rays.time[k] = 0.0f;
    rays.mask[k] = 0xFFFFFFFFu;
    rays.id[k] = static_cast<unsigned>(k);
    rays.flags[k] = 0;
  }
  RTCIntersectContext context;
  rtcInitIntersectContext(&context);
  context.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;
  rtcOccluded16(packet.valid, embree_->scene, &context, &rays);
  uint32_t blocked = 0;
  // Embree marks an occluded ray by setting tfar to -inf.
  for (int k = 0; k < RayPacket16::kSize; ++k)
    if (packet.valid[k] && rays.tfar[k] < 0.0f) blocked |= 1u << k;
  return blocked;
}

void RayTracer::ThrowIfDeviceError() const { embree_->ThrowIfError(); }

std::vector<uint8_t> RayTracer::Occluded(const RayBatch& rays) const {
  CheckBatch(rays);
  const size_t n = static_cast<size_t>(rays.origins.rows());
  std::vector<uint8_t> occluded(n, 0);
  tbb::parallel_for(tbb::blocked_range<size_t>(0, n, kStreamSize), [&](const tbb::blocked_range<size_t>& r) {
    RTCRay stream[kStreamSize];
    for (size_t begin = r.begin(); begin < r.end(); begin += kStreamSize) {
      const size_t count = std::min(kStreamSize, r.end() - begin);
      for (size_t k = 0; k < count; ++k) FillRay(rays, begin + k, stream[k]);
      RTCIntersectContext context;
      rtcInitIntersectContext(&context);
      rtcOccluded1M(embree_->scene, &context, stream, static_cast<unsigned>(count), sizeof(RTCRay));
      // Embree marks an occluded ray by setting tfar to -inf.
      for (size_t k = 0; k < count; ++k) occluded[begin + k] = stream[k].tfar < 0.0f ? 1 : 0;
    }
  });
  embree_->ThrowIfError();
  return occluded;
}

}  // namespace sunshift
