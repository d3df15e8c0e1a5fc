#include "relight/caster.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <ctime>
#include <cmath>
#include <deque>
#include <limits>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "core/error.h"

namespace sunshift {
namespace {

using Vec3f = Eigen::Vector3f;

double BboxDiagonal(const Mesh& mesh) {
  if (mesh.vertices.rows() == 0) return 1.0;
  return std::max(
      static_cast<double>((mesh.vertices.colwise().maxCoeff() - mesh.vertices.colwise().minCoeff()).norm()), 1e-6);
}

// Unit sun direction, or Error: zero, non-finite, or at/below the horizon.
Eigen::Vector3d CheckedSun(const Eigen::Vector3d& sun, const Eigen::Vector3d& up, const char* what) {
  const double norm = sun.norm();
  if (!std::isfinite(norm) || norm < 1e-9)
    throw Error(Format(what, ": sun direction must be a finite non-zero vector, got (", sun.x(), ", ", sun.y(),
                       ", ", sun.z(), ")"));
  const Eigen::Vector3d unit = sun / norm;
  if (!(unit.dot(up.normalized()) > 0.0))
    throw Error(Format(what, ": sun is at or below the horizon (up · ω = ", unit.dot(up.normalized()),
                       "): it casts no usable shadows"));
  return unit;
}

void CheckSize(const char* what, int w, int h, int channels, int want_w, int want_h, int want_channels) {
  if (w != want_w || h != want_h || channels != want_channels)
    throw Error(Format("caster: ", what, " is ", w, "x", h, "x", channels, ", expected ", want_w, "x", want_h, "x",
                       want_channels, " (the camera's size)"));
}

Vec3f Pixel3(const Image& image, int x, int y) { return Eigen::Map<const Vec3f>(image.pixel(x, y)); }

// Keeps the triangles with keep[t] and the vertices they use (in their order).
Mesh CompactMesh(const Points3f& vertices, const Triangles& triangles, const std::vector<uint8_t>& keep) {
  std::vector<int32_t> remap(static_cast<size_t>(vertices.rows()), -1);
  size_t kept_triangles = 0;
  for (Eigen::Index t = 0; t < triangles.rows(); ++t) {
    if (!keep[static_cast<size_t>(t)]) continue;
    ++kept_triangles;
    for (int k = 0; k < 3; ++k) remap[static_cast<size_t>(triangles(t, k))] = 0;
  }
  int32_t kept_vertices = 0;
  for (int32_t& r : remap)
    if (r == 0) r = kept_vertices++;
  Mesh mesh;
  mesh.vertices.resize(kept_vertices, 3);
  for (size_t i = 0; i < remap.size(); ++i)
    if (remap[i] >= 0) mesh.vertices.row(remap[i]) = vertices.row(static_cast<Eigen::Index>(i));
  mesh.triangles.resize(static_cast<Eigen::Index>(kept_triangles), 3);
  Eigen::Index row = 0;
  for (Eigen::Index t = 0; t < triangles.rows(); ++t) {
    if (!keep[static_cast<size_t>(t)]) continue;
    for (int k = 0; k < 3; ++k) mesh.triangles(row, k) = remap[static_cast<size_t>(triangles(t, k))];
    ++row;
  }
  return mesh;
}

constexpr int kDx[8] = {-1, 0, 1, -1, 1, -1, 0, 1};
constexpr int kDy[8] = {-1, -1, -1, 0, 0, 1, 1, 1};

// Per triangle of the tracer's mesh, how many of the rays cross it (every crossing along a ray,
// not only the first: a lit pixel's sun ray says nothing blocks it, so it contradicts every
// triangle on its way). At most kMaxCrossings per ray, which bounds the work on closed proxies.
// With `weights` (one per ray), each crossing counts its ray's weight instead of 1; the sums run
// over the rays in order, pass by pass, so the result does not depend on the threads.
template <typename Count>
std::vector<Count> CountCrossingsWeighted(const RayTracer& tracer, const RayBatch& rays,
                                          const std::vector<float>* weights) {
  constexpr int kMaxCrossings = 8;
  std::vector<Count> crossings(tracer.mesh().triangle_count(), Count(0));
  const float skip = static_cast<float>(1e-5 * BboxDiagonal(tracer.mesh()));
  RayBatch batch = rays;
  std::vector<float> weight;
  if (weights) {
    SUNSHIFT_CHECK(weights->size() == static_cast<size_t>(rays.origins.rows()));
    weight = *weights;
  }
  for (int pass = 0; pass < kMaxCrossings && batch.origins.rows() > 0; ++pass) {
    const HitBatch hits = tracer.Intersect(batch);
    Eigen::Index next = 0;
    for (Eigen::Index i = 0; i < batch.origins.rows(); ++i) {
      const int32_t t = hits.triangle[static_cast<size_t>(i)];
      if (t < 0) continue;
      crossings[static_cast<size_t>(t)] += weights ? Count(weight[static_cast<size_t>(i)]) : Count(1);
      // Continue just past the hit (Embree's t is in units of the direction, unit here).
      batch.origins.row(next) = batch.origins.row(i) + hits.t[static_cast<size_t>(i)] * batch.directions.row(i);
      batch.directions.row(next) = batch.directions.row(i);
      if (weights) weight[static_cast<size_t>(next)] = weight[static_cast<size_t>(i)];
      ++next;
    }
    batch.origins.conservativeResize(next, 3);
    batch.directions.conservativeResize(next, 3);
    if (weights) weight.resize(static_cast<size_t>(next));
    batch.t_near = std::max(batch.t_near, skip);
  }
  return crossings;
}

std::vector<int> CountCrossings(const RayTracer& tracer, const RayBatch& rays) {
  return CountCrossingsWeighted<int>(tracer, rays, nullptr);
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// Stage 8: the per-view caster
// ---------------------------------------------------------------------------------------------

ViewCaster BuildViewCaster(const CasterInput& in, const CasterOptions& options) {
  const int w = in.camera.width(), h = in.camera.height();
  const PixelLighting& L = in.lighting;
  CheckSize("covered mask", L.covered.width(), L.covered.height(), L.covered.channels(), w, h, 1);
  CheckSize("position map", L.position_world.width(), L.position_world.height(), L.position_world.channels(), w, h, 3);
  CheckSize("normal map", L.normal_world.width(), L.normal_world.height(), L.normal_world.channels(), w, h, 3);
  CheckSize("visibility", in.visibility.width(), in.visibility.height(), in.visibility.channels(), w, h, 1);
  CheckSize("shadow labels", in.shadow_label.width(), in.shadow_label.height(), in.shadow_label.channels(), w, h, 1);
  if (!(in.up.norm() > 1e-9) || !in.up.allFinite()) throw Error("caster: the up vector must be finite and non-zero");
  const Eigen::Vector3d up = in.up.normalized();
  const Eigen::Vector3d sun = CheckedSun(in.sun_direction, up, "caster");
  const Vec3f omega = sun.cast<float>();
  const double diagonal = BboxDiagonal(in.proxy.mesh());
  const float offset = static_cast<float>(options.ray_offset * diagonal);
  const size_t n_pixels = static_cast<size_t>(w) * h;
  const auto at = [w](int x, int y) { return static_cast<size_t>(y) * w + x; };

  ViewCaster out;
  CasterCounts& counts = out.counts;
  out.shadow_mask.Resize(w, h, 1, 0);
  out.moved_to_light.Resize(w, h, 1, 0);
  out.caster_distance.Resize(w, h, 1, 0.0f);

  // Ray origins (point + offset along the normal) and camera depths of covered pixels.
  std::vector<Vec3f> origin(n_pixels, Vec3f::Zero());
  std::vector<float> depth(n_pixels, 0.0f);
  const Eigen::Matrix3f rotation = in.camera.camera_from_world_rotation().cast<float>();
  const Vec3f translation = in.camera.camera_from_world_translation().cast<float>();
  Mask& shadow = out.shadow_mask;
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      if (!L.covered.at(x, y)) continue;
      ++counts.covered_pixels;
      const Vec3f p = Pixel3(L.position_world, x, y), n = Pixel3(L.normal_world, x, y);
      if (!p.allFinite() || !n.allFinite())
        throw Error(Format("caster: non-finite position or normal at covered pixel (", x, ", ", y, ")"));
      origin[at(x, y)] = p + offset * n;
      depth[at(x, y)] = (rotation * p + translation).z();
      if (n.dot(omega) <= kGrazingSunCosine) {
        ++counts.attached_pixels;  // attached shadow: the relight's n · ω' test handles it
        continue;
      }
      const float v = in.visibility.at(x, y), label = in.shadow_label.at(x, y);
      // Label 0 is shadow (0.5 unlabelled, 1 light); v < τ_s adds what the binary labels missed.
      if (label < 0.25f || v < static_cast<float>(options.shadow_visibility)) shadow.at(x, y) = 1;
    }

  // One sun ray per shadow pixel against the proxy: the caster distance where it hits.
  std::vector<size_t> shadow_pixels;
  for (size_t p = 0; p < n_pixels; ++p)
    if (shadow.values()[p]) shadow_pixels.push_back(p);
  counts.shadow_pixels = shadow_pixels.size();
  std::vector<float> distance(n_pixels, -1.0f);  // < 0: unknown
  {
    const HitBatch hits = in.proxy.Intersect(ParallelRays(origin, shadow_pixels, omega));
    out.proxy_triangle.assign(n_pixels, -1);
    for (size_t i = 0; i < shadow_pixels.size(); ++i)
      if (std::isfinite(hits.t[i])) {
        distance[shadow_pixels[i]] = hits.t[i];
        out.proxy_triangle[shadow_pixels[i]] = hits.triangle[i];
        ++counts.proxy_hits;
      }
  }

  // 8-connected shadow clusters, labelled in scan order (deterministic).
  std::vector<int> cluster(n_pixels, -1);
  std::vector<std::vector<size_t>> members;
  for (const size_t seed : shadow_pixels) {
    if (cluster[seed] >= 0) continue;
    const int id = static_cast<int>(members.size());
    members.emplace_back();
    std::deque<size_t> queue{seed};
    cluster[seed] = id;
    while (!queue.empty()) {
      const size_t p = queue.front();
      queue.pop_front();
      members[id].push_back(p);
      const int x = static_cast<int>(p % w), y = static_cast<int>(p / w);
      for (int k = 0; k < 8; ++k) {
        const int nx = x + kDx[k], ny = y + kDy[k];
        if (nx < 0 || ny < 0 || nx >= w || ny >= h) continue;
        const size_t q = at(nx, ny);
        if (shadow.values()[q] && cluster[q] < 0) {
          cluster[q] = id;
          queue.push_back(q);
        }
      }
    }
  }
  counts.clusters = members.size();
  enum class Fate { kNearest, kStanding, kLight };
  std::vector<Fate> fate(members.size(), Fate::kNearest);
  for (size_t c = 0; c < members.size(); ++c) {
    size_t hits = 0;
    for (const size_t p : members[c]) hits += distance[p] >= 0.0f ? 1 : 0;
    const double support = static_cast<double>(hits) / static_cast<double>(members[c].size());
    if (members[c].size() < static_cast<size_t>(std::max(options.min_cluster_pixels, 0))) {
      fate[c] = Fate::kLight;
      ++counts.clusters_removed_small;
    } else if (hits == 0 || support < options.min_cluster_proxy_hits) {  // no distance to spread
      if (options.unsupported_clusters == UnsupportedClusters::kToLight) {
        fate[c] = Fate::kLight;
        ++counts.clusters_removed_unsupported;
      } else {
        fate[c] = Fate::kStanding;
        ++counts.clusters_standing;
      }
    }
    if (fate[c] == Fate::kLight)
      for (const size_t p : members[c]) {
        shadow.values()[p] = 0;
        out.proxy_triangle[p] = -1;
        out.moved_to_light.values()[p] = 1;
        ++counts.pixels_moved_to_light;
      }
  }

  // Thesis fill: a pixel without a hit takes the distance of the nearest hit (8-connected geodesic
  // distance inside its cluster, multi-source breadth-first from the hits in scan order).
  {
    std::deque<size_t> queue;
    std::vector<float> filled = distance;
    for (const size_t p : shadow_pixels)
      if (fate[cluster[p]] == Fate::kNearest && distance[p] >= 0.0f) queue.push_back(p);
    while (!queue.empty()) {
      const size_t p = queue.front();
      queue.pop_front();
      const int x = static_cast<int>(p % w), y = static_cast<int>(p / w);
      for (int k = 0; k < 8; ++k) {
        const int nx = x + kDx[k], ny = y + kDy[k];
        if (nx < 0 || ny < 0 || nx >= w || ny >= h) continue;
        const size_t q = at(nx, ny);
        if (cluster[q] == cluster[p] && filled[q] < 0.0f) {
          filled[q] = filled[p];
          ++counts.filled_nearest;
          queue.push_back(q);
        }
      }
    }
    for (const size_t p : shadow_pixels)
      if (fate[cluster[p]] == Fate::kNearest) distance[p] = filled[p];
  }

  // Standing-prism prior for unsupported clusters (CasterOptions::unsupported_clusters). Each
  // pixel's run along the sun's image direction goes from its root (sun-side shadow edge) to its tip;
  // s = |P − root| and L = |tip − root| are horizontal distances. A vertical prism of height H and
  // chord c along the sun casts a run L = c + H·cot(el), and the pixel at s is shadowed by the prism's
  // far side at height (s − c)·tan(el), i.e. t = (s − c) / cos(el), clamped to >= 1 px. The runs at
  // the shadow's lateral ends have c -> 0, so H·cot(el) is a low percentile of L over the cluster.
  const Vec3f up_f = up.cast<float>();
  const Vec3f omega_h = omega - omega.dot(up_f) * up_f;
  const float cos_elevation = std::max(omega_h.norm(), 1e-3f);
  const float max_distance = static_cast<float>(2.0 * diagonal);
  const float focal = static_cast<float>(std::max(in.camera.focal_x(), 1e-9));
  const auto horizontal = [&](const Vec3f& d) { return (d - d.dot(up_f) * up_f).norm(); };
  // Marches from pixel p along the image direction of +ω (sign 1) or −ω (sign −1) to the shadow's
  // edge: the midpoint between the last shadow pixel and the first covered lit one (or the last
  // shadow pixel at the image border / next to uncovered pixels). nullopt if the sun is at the
  // zenith or the direction has no extent in the image.
  const auto march = [&](size_t p, float sign) -> std::optional<Vec3f> {
    const int x = static_cast<int>(p % w), y = static_cast<int>(p / w);
    const float footprint = std::max(depth[p], 1e-6f) / focal;
    // Along the receiver, towards the sun's horizontal direction (where a vertical edge's shadow
    // runs): ω_h projected on the tangent plane.
    const Vec3f n = Eigen::Map<const Vec3f>(L.normal_world.data() + 3 * p);
    const Vec3f toward = omega_h - omega_h.dot(n) * n;
    if (!(toward.norm() > 1e-4f)) return std::nullopt;
    const auto a = in.camera.ImageFromWorld(origin[p].cast<double>());
    const auto b = in.camera.ImageFromWorld((origin[p] + sign * 4.0f * footprint * toward.normalized()).cast<double>());
    if (!a || !b || !((*b - *a).norm() > 1e-6)) return std::nullopt;
    const Eigen::Vector2d step = (*b - *a).normalized();
    size_t last = p;
    for (int k = 1; k <= w + h; ++k) {
      const int qx = static_cast<int>(std::floor(x + 0.5 + k * step.x()));
      const int qy = static_cast<int>(std::floor(y + 0.5 + k * step.y()));
      if (qx < 0 || qy < 0 || qx >= w || qy >= h) break;
      const size_t q = at(qx, qy);
      if (q == last) continue;
      if (!shadow.values()[q]) {
        if (L.covered.values()[q]) return Vec3f(0.5f * (origin[last] + origin[q]));
        break;
      }
      last = q;
    }
    return origin[last];
  };
  for (size_t c = 0; c < members.size(); ++c) {
    if (fate[c] != Fate::kStanding) continue;
    const size_t n = members[c].size();
    std::vector<float> s(n, 0.0f), run(n, 0.0f);
    std::vector<uint8_t> ok(n, 0);
    for (size_t i = 0; i < n; ++i) {
      const size_t p = members[c][i];
      const std::optional<Vec3f> root = march(p, 1.0f), tip = march(p, -1.0f);
      if (!root || !tip) continue;
      s[i] = horizontal(origin[p] - *root);
      run[i] = horizontal(*tip - *root);
      ok[i] = 1;
    }
    std::vector<float> runs;
    for (size_t i = 0; i < n; ++i)
      if (ok[i]) runs.push_back(run[i]);
    float shadow_length = 0.0f;  // H · cot(el)
    if (!runs.empty()) {
      const size_t k = static_cast<size_t>(options.standing_run_percentile * static_cast<double>(runs.size() - 1));
      std::nth_element(runs.begin(), runs.begin() + static_cast<std::ptrdiff_t>(k), runs.end());
      shadow_length = runs[k];
    }
    for (size_t i = 0; i < n; ++i) {
      const size_t p = members[c][i];
      const float footprint = std::max(depth[p], 0.0f) / focal;  // metres per pixel, frontal
      const float chord = std::max(run[i] - shadow_length, 0.0f);
      // No direction to march (sun at the zenith, or seen end-on): the caster sits one pixel up.
      distance[p] = ok[i] ? std::clamp((s[i] - chord) / cos_elevation, footprint, max_distance) : footprint;
      ++counts.filled_standing;
    }
  }

  // Vertex grid: lifted shadow pixels, and a ring of lit neighbours placed half a pixel out (the
  // midpoint with their shadow neighbours, lifted by those), so the sheet covers whole shadow pixels
  // and its edge passes between a boundary pixel's centre and its lit neighbour's.
  std::vector<int32_t> vertex(n_pixels, -1);
  std::vector<Vec3f> vertices;
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const size_t p = at(x, y);
      if (!L.covered.values()[p]) continue;
      Vec3f v = Vec3f::Zero();
      if (shadow.values()[p]) {
        v = origin[p] + distance[p] * omega;
        out.caster_distance.values()[p] = distance[p];
      } else {
        int neighbours = 0;
        for (int k = 0; k < 8; ++k) {
          const int nx = x + kDx[k], ny = y + kDy[k];
          if (nx < 0 || ny < 0 || nx >= w || ny >= h) continue;
          const size_t q = at(nx, ny);
          if (!shadow.values()[q]) continue;
          if (std::abs(depth[q] - depth[p]) > options.max_depth_jump * std::max(depth[p], depth[q])) continue;
          v += 0.5f * (origin[p] + origin[q]) + distance[q] * omega;
          ++neighbours;
        }
        if (neighbours == 0) continue;
        v /= static_cast<float>(neighbours);
      }
      vertex[p] = static_cast<int32_t>(vertices.size());
      vertices.push_back(v);
    }

  // Two triangles per 2x2 block of grid vertices that holds a shadow pixel and no depth jump.
  std::vector<Eigen::Vector3i> triangles;
  std::vector<int32_t> triangle_pixel;
  for (int y = 0; y + 1 < h; ++y)
    for (int x = 0; x + 1 < w; ++x) {
      const size_t block[4] = {at(x, y), at(x + 1, y), at(x, y + 1), at(x + 1, y + 1)};
      bool complete = true, any_shadow = false;
      float dmin = std::numeric_limits<float>::infinity(), dmax = 0.0f;
      for (const size_t p : block) {
        if (vertex[p] < 0) complete = false;
        else {
          any_shadow = any_shadow || shadow.values()[p];
          dmin = std::min(dmin, depth[p]);
          dmax = std::max(dmax, depth[p]);
        }
      }
      if (!complete || !any_shadow || dmax - dmin > options.max_depth_jump * dmax) continue;
      // Nor pixels whose casters are different occluders (a pole's shadow on a wall's): the
      // triangle joining them is a curtain along the sun rays, invisible at ω, that any other sun
      // sees broadside and turns into a wide false shadow.
      float cmin = std::numeric_limits<float>::infinity(), cmax = 0.0f, footprint = 0.0f;
      for (const size_t p : block)
        if (shadow.values()[p]) {
          cmin = std::min(cmin, distance[p]);
          cmax = std::max(cmax, distance[p]);
          footprint = std::max(footprint, depth[p] / focal);
        }
      if (cmax - cmin > std::max(static_cast<float>(options.max_caster_distance_jump) * cmax,
                                 static_cast<float>(options.caster_distance_jump_floor_px) * footprint)) {
        ++counts.blocks_split_caster_jump;
        continue;
      }
      triangles.emplace_back(vertex[block[0]], vertex[block[1]], vertex[block[3]]);
      triangles.emplace_back(vertex[block[0]], vertex[block[3]], vertex[block[2]]);
      triangle_pixel.push_back(static_cast<int32_t>(block[0]));
      triangle_pixel.push_back(static_cast<int32_t>(block[0]));
    }
  counts.triangles_built = triangles.size();

  // The sheet, then carving: sun rays from lit pixels must not be blocked; triangles crossed by
  // more than ε of them go.
  Mesh sheet;
  sheet.vertices.resize(static_cast<Eigen::Index>(vertices.size()), 3);
  for (size_t i = 0; i < vertices.size(); ++i) sheet.vertices.row(static_cast<Eigen::Index>(i)) = vertices[i].transpose();
  sheet.triangles.resize(static_cast<Eigen::Index>(triangles.size()), 3);
  for (size_t t = 0; t < triangles.size(); ++t) sheet.triangles.row(static_cast<Eigen::Index>(t)) = triangles[t].transpose();
  std::vector<uint8_t> keep(triangles.size(), 1);
  if (!triangles.empty()) {
    const RayTracer tracer(sheet);
    std::vector<size_t> lit;
    for (size_t p = 0; p < n_pixels; ++p)
      if (L.covered.values()[p] && !shadow.values()[p] &&
          Eigen::Map<const Vec3f>(L.normal_world.data() + 3 * p).dot(omega) > 0.0f)
        lit.push_back(p);
    counts.lit_rays = lit.size();
    const std::vector<int> lit_hits = CountCrossings(tracer, ParallelRays(origin, lit, omega));
    for (size_t t = 0; t < triangles.size(); ++t)
      if (lit_hits[t] > options.max_lit_hits) {
        keep[t] = 0;
        ++counts.triangles_removed_lit;
      }
  }
  out.mesh = CompactMesh(sheet.vertices, sheet.triangles, keep);
  for (size_t t = 0; t < triangles.size(); ++t)
    if (keep[t]) out.triangle_pixel.push_back(triangle_pixel[t]);
  return out;
}

std::vector<int> ProxyLitCrossings(const PixelLighting& lighting, const Mask& shadow_mask, const RayTracer& proxy,
                                   const Eigen::Vector3d& sun_direction, double ray_offset) {
  const int w = lighting.covered.width(), h = lighting.covered.height();
  CheckSize("shadow mask", shadow_mask.width(), shadow_mask.height(), shadow_mask.channels(), w, h, 1);
  CheckSize("position map", lighting.position_world.width(), lighting.position_world.height(),
            lighting.position_world.channels(), w, h, 3);
  CheckSize("normal map", lighting.normal_world.width(), lighting.normal_world.height(),
            lighting.normal_world.channels(), w, h, 3);
  const Vec3f omega = sun_direction.normalized().cast<float>();
  const float offset = static_cast<float>(ray_offset * BboxDiagonal(proxy.mesh()));
  std::vector<Vec3f> origins;
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      if (!lighting.covered.at(x, y) || shadow_mask.at(x, y)) continue;
      const Vec3f p = Pixel3(lighting.position_world, x, y), n = Pixel3(lighting.normal_world, x, y);
      if (!p.allFinite() || !n.allFinite() || !(n.dot(omega) > 0.0f)) continue;
      origins.push_back(p + offset * n);
    }
  RayBatch rays = ParallelRays(origins, omega);
  rays.t_near = offset;
  return CountCrossings(proxy, rays);
}

ViewCaster CasterWhereProxyDisagrees(const ViewCaster& caster, const std::vector<int>& proxy_lit_crossings,
                                     int max_lit_hits, SheetSelectionCounts* counts) {
  const int w = caster.shadow_mask.width(), h = caster.shadow_mask.height();
  const size_t n_pixels = static_cast<size_t>(w) * h;
  SUNSHIFT_CHECK(caster.triangle_pixel.size() == caster.mesh.triangle_count());
  SUNSHIFT_CHECK(caster.proxy_triangle.size() == n_pixels);
  // Per pixel: shadow whose sun ray lands on an uncontradicted proxy triangle.
  std::vector<uint8_t> agrees(n_pixels, 0);
  for (size_t p = 0; p < n_pixels; ++p) {
    const int32_t t = caster.proxy_triangle[p];
    agrees[p] = caster.shadow_mask.values()[p] && t >= 0 && static_cast<size_t>(t) < proxy_lit_crossings.size() &&
                proxy_lit_crossings[static_cast<size_t>(t)] <= max_lit_hits;
  }
  const size_t n_tri = caster.mesh.triangle_count();
  std::vector<uint8_t> keep(n_tri, 1);
  SheetSelectionCounts local;
  local.triangles_in = n_tri;
  for (size_t t = 0; t < n_tri; ++t) {
    const int32_t top_left = caster.triangle_pixel[t];
    const int x = top_left % w, y = top_left / w;
    bool any_shadow = false, all_agree = true;
    for (int k = 0; k < 4; ++k) {
      const int px = x + (k & 1), py = y + (k >> 1);
      if (px >= w || py >= h) continue;
      const size_t p = static_cast<size_t>(py) * w + px;
      if (!caster.shadow_mask.values()[p]) continue;  // a ring vertex: lit
      any_shadow = true;
      all_agree = all_agree && agrees[p];
    }
    if (any_shadow && all_agree) {
      keep[t] = 0;
      ++local.triangles_on_proxy;
    }
  }
  ViewCaster out;
  out.shadow_mask = caster.shadow_mask;
  out.moved_to_light = caster.moved_to_light;
  out.caster_distance = caster.caster_distance;
  out.proxy_triangle = caster.proxy_triangle;
  out.counts = caster.counts;
  out.mesh = CompactMesh(caster.mesh.vertices, caster.mesh.triangles, keep);
  for (size_t t = 0; t < n_tri; ++t)
    if (keep[t]) out.triangle_pixel.push_back(caster.triangle_pixel[t]);
  if (counts) *counts = local;
  return out;
}

namespace {
double Smoothstep(double t) {
  t = std::clamp(t, 0.0, 1.0);
  return t * t * (3.0 - 2.0 * t);
}
}  // namespace

bool NarrowVoteValid(const FusionOptions& o) {
  return std::isfinite(o.narrow_v_ramp) && o.narrow_v_ramp >= 0.0 && o.narrow_v_ramp <= 1.0 &&
         std::isfinite(o.narrow_cluster_ramp) && o.narrow_cluster_ramp >= 0.0 && o.narrow_cluster_ramp <= 1.0 &&
         std::isfinite(o.narrow_max_lit) && o.narrow_max_lit >= 0.0;
}

double LitRayWeight(double v, const FusionOptions& options) {
  if (options.lit_vote == LitVote::kThreshold) return 1.0;
  if (!std::isfinite(v)) return 0.0;
  if (options.lit_vote == LitVote::kNarrow) {
    // A ramp of 0 (or none left above τ_s): the threshold's step.
    const double span = std::min(options.narrow_v_ramp, 1.0 - options.shadow_visibility);
    if (!(span > 1e-9)) return v >= options.shadow_visibility ? 1.0 : 0.0;
    return Smoothstep((v - options.shadow_visibility) / span);
  }
  const double span = 1.0 - options.shadow_visibility;
  if (!(span > 1e-9)) return v >= options.shadow_visibility ? 1.0 : 0.0;  // τ_s = 1: no ramp left
  const double t = std::clamp((v - options.shadow_visibility) / span, 0.0, 1.0);
  return t * t * (3.0 - 2.0 * t);
}

double RemovedClusterWeight(size_t size, int min_cluster_pixels, const FusionOptions& options) {
  if (options.lit_vote == LitVote::kThreshold || min_cluster_pixels <= 0) return 1.0;
  const double m = static_cast<double>(min_cluster_pixels), s = static_cast<double>(size);
  if (options.lit_vote == LitVote::kNarrow) {
    const double span = options.narrow_cluster_ramp * m;
    if (!(span > 1e-9)) return s < m ? 1.0 : 0.0;  // no ramp: the threshold's whole vote
    return Smoothstep((m - s) / span);
  }
  return std::clamp(1.0 - s / m, 0.0, 1.0);
}

Mesh FuseCasters(const std::vector<const ViewCaster*>& casters, const std::vector<FusionView>& views,
                 const RayTracer& proxy, const Eigen::Vector3d& sun_direction, const Eigen::Vector3d& up,
                 const FusionOptions& options, FusionCounts* counts) {
  if (!(up.norm() > 1e-9) || !up.allFinite()) throw Error("caster fusion: the up vector must be finite and non-zero");
  const Vec3f omega = CheckedSun(sun_direction, up.normalized(), "caster fusion").cast<float>();
  FusionCounts local;
  Mesh all;
  Eigen::Index n_vertices = 0, n_triangles = 0;
  for (const ViewCaster* c : casters) {
    SUNSHIFT_CHECK(c != nullptr);
    SUNSHIFT_CHECK(c->triangle_pixel.size() == c->mesh.triangle_count());
    if (c->mesh.triangle_count() > 0) ValidateMesh(c->mesh, "caster");
    n_vertices += c->mesh.vertices.rows();
    n_triangles += c->mesh.triangles.rows();
  }
  all.vertices.resize(n_vertices, 3);
  all.triangles.resize(n_triangles, 3);
  std::vector<std::pair<size_t, int32_t>> source;  // per fused triangle: (caster, pixel)
  source.reserve(static_cast<size_t>(n_triangles));
  Eigen::Index v0 = 0, t0 = 0;
  for (size_t c = 0; c < casters.size(); ++c) {
    const Mesh& m = casters[c]->mesh;
    all.vertices.middleRows(v0, m.vertices.rows()) = m.vertices;
    all.triangles.middleRows(t0, m.triangles.rows()) = m.triangles.array() + static_cast<int32_t>(v0);
    for (const int32_t pixel : casters[c]->triangle_pixel) source.emplace_back(c, pixel);
    v0 += m.vertices.rows();
    t0 += m.triangles.rows();
  }
  local.triangles_in = static_cast<size_t>(n_triangles);
  if (n_triangles == 0) {
    if (counts) *counts = local;
    return all;
  }

  // Lit rays of every view, with their weights (LitRayWeight).
  const bool continuous = options.lit_vote != LitVote::kThreshold;  // weighted: kContinuous or kNarrow
  if (options.lit_vote == LitVote::kNarrow && !NarrowVoteValid(options))
    throw Error(Format("caster fusion: the narrow lit vote's ramps must be in [0, 1] and its max_lit finite and >= 0 "
                       "(got v_ramp ", options.narrow_v_ramp, ", cluster_ramp ", options.narrow_cluster_ramp,
                       ", max_lit ", options.narrow_max_lit, ")"));
  const float offset = static_cast<float>(options.ray_offset * BboxDiagonal(proxy.mesh()));
  std::vector<Vec3f> origins;
  std::vector<float> weights;
  for (const FusionView& view : views) {
    const PixelLighting& L = view.lighting;
    const int w = L.covered.width(), h = L.covered.height();
    CheckSize("fusion shadow mask", view.shadow_mask.width(), view.shadow_mask.height(), view.shadow_mask.channels(), w,
              h, 1);
    CheckSize("fusion position map", L.position_world.width(), L.position_world.height(), L.position_world.channels(),
              w, h, 3);
    CheckSize("fusion normal map", L.normal_world.width(), L.normal_world.height(), L.normal_world.channels(), w, h, 3);
    if (continuous) {
      if (!view.visibility || !view.moved_to_light)
        throw InternalError("caster fusion: the weighted lit vote needs each view's visibility and moved_to_light");
      CheckSize("fusion visibility", view.visibility->width(), view.visibility->height(), view.visibility->channels(),
                w, h, 1);
      CheckSize("fusion moved-to-light mask", view.moved_to_light->width(), view.moved_to_light->height(),
                view.moved_to_light->channels(), w, h, 1);
    }
    // kContinuous: a removed cluster's pixels weigh 1 − size / min_cluster_pixels, so that a
    // cluster crossing the size threshold (kept: shadow, weight 0; removed: lit) moves the vote by
    // 1 / min_cluster_pixels per pixel instead of 1. Removed clusters are the 8-connected
    // components of moved_to_light (two of them cannot touch: they would be one cluster).
    std::vector<float> moved_weight;
    if (continuous && view.min_cluster_pixels > 0) {
      moved_weight.assign(static_cast<size_t>(w) * h, 1.0f);
      std::vector<uint8_t> seen(moved_weight.size(), 0);
      std::vector<size_t> component;
      for (size_t seed = 0; seed < seen.size(); ++seed) {
        if (seen[seed] || !view.moved_to_light->values()[seed]) continue;
        component.assign(1, seed);
        seen[seed] = 1;
        for (size_t i = 0; i < component.size(); ++i) {
          const int cx = static_cast<int>(component[i] % w), cy = static_cast<int>(component[i] / w);
          for (int k = 0; k < 8; ++k) {
            const int nx = cx + kDx[k], ny = cy + kDy[k];
            if (nx < 0 || ny < 0 || nx >= w || ny >= h) continue;
            const size_t q = static_cast<size_t>(ny) * w + nx;
            if (!seen[q] && view.moved_to_light->values()[q]) {
              seen[q] = 1;
              component.push_back(q);
            }
          }
        }
        const float weight = static_cast<float>(RemovedClusterWeight(component.size(), view.min_cluster_pixels, options));
        for (const size_t q : component) moved_weight[q] = weight;
      }
    }
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) {
        if (!L.covered.at(x, y) || view.shadow_mask.at(x, y)) continue;
        const Vec3f p = Pixel3(L.position_world, x, y), n = Pixel3(L.normal_world, x, y);
        if (!p.allFinite() || !n.allFinite() || !(n.dot(omega) > 0.0f)) continue;
        // Only where v decides the mask (stage 8's shadow is label shadow ∨ v < τ_s, on pixels
        // facing the sun beyond the grazing bound) does the weight follow v; attached pixels and
        // removed clusters are lit evidence whatever their v, as with the threshold vote.
        const bool v_decides = continuous && n.dot(omega) > kGrazingSunCosine && !view.moved_to_light->at(x, y);
        double weight = v_decides ? LitRayWeight(view.visibility->at(x, y), options) : 1.0;
        if (!moved_weight.empty() && view.moved_to_light->at(x, y))
          weight = moved_weight[static_cast<size_t>(y) * w + x];
        if (!(weight > 0.0)) continue;  // v at τ_s: no evidence, no ray
        origins.push_back(p + offset * n);
        weights.push_back(static_cast<float>(weight));
      }
  }
  local.lit_rays = origins.size();
  const RayBatch rays = ParallelRays(origins, omega);
  const RayTracer tracer(all);
  // Unit weights sum to exact integers in double: kThreshold is the integer count it always was.
  const std::vector<double> crossings = CountCrossingsWeighted<double>(tracer, rays, continuous ? &weights : nullptr);

  // Votes in each caster's own image, summed over a (2r+1)² window of its pixels: a refuted
  // region collects many votes whatever the views' relative resolutions, a grazing ray one or two.
  std::vector<std::vector<double>> window_votes(casters.size());
  for (size_t c = 0; c < casters.size(); ++c) {
    const int w = casters[c]->shadow_mask.width(), h = casters[c]->shadow_mask.height();
    std::vector<double> votes(static_cast<size_t>(w) * h, 0.0);
    for (size_t t = 0; t < source.size(); ++t)
      if (source[t].first == c && source[t].second >= 0 && static_cast<size_t>(source[t].second) < votes.size())
        votes[static_cast<size_t>(source[t].second)] += crossings[t];
    // Box sum by a summed-area table.
    std::vector<double> integral(static_cast<size_t>(w + 1) * (h + 1), 0.0);
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x)
        integral[static_cast<size_t>(y + 1) * (w + 1) + x + 1] = votes[static_cast<size_t>(y) * w + x] +
                                                                 integral[static_cast<size_t>(y) * (w + 1) + x + 1] +
                                                                 integral[static_cast<size_t>(y + 1) * (w + 1) + x] -
                                                                 integral[static_cast<size_t>(y) * (w + 1) + x];
    const int r = std::max(options.window_radius, 0);
    window_votes[c].assign(votes.size(), 0.0);
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) {
        const int x0 = std::max(0, x - r), x1 = std::min(w, x + r + 1), y0 = std::max(0, y - r), y1 = std::min(h, y + r + 1);
        window_votes[c][static_cast<size_t>(y) * w + x] =
            integral[static_cast<size_t>(y1) * (w + 1) + x1] - integral[static_cast<size_t>(y0) * (w + 1) + x1] -
            integral[static_cast<size_t>(y1) * (w + 1) + x0] + integral[static_cast<size_t>(y0) * (w + 1) + x0];
      }
  }
  std::vector<uint8_t> keep(source.size(), 1);
  const double max_lit =
      options.lit_vote == LitVote::kNarrow ? options.narrow_max_lit : static_cast<double>(options.max_lit_hits);
  for (size_t t = 0; t < source.size(); ++t) {
    const auto& [c, pixel] = source[t];
    if (pixel >= 0 && window_votes[c][static_cast<size_t>(pixel)] > max_lit) {
      keep[t] = 0;
      ++local.triangles_removed;
    }
  }
  if (counts) *counts = local;
  return CompactMesh(all.vertices, all.triangles, keep);
}

// ---------------------------------------------------------------------------------------------
// Stage 9: visibility for a new sun
// ---------------------------------------------------------------------------------------------

double CasterWeight(const Eigen::Vector3d& photographed, const Eigen::Vector3d& new_sun, const Eigen::Vector3d& up,
                    double zero_weight_azimuth_deg) {
  if (!(up.norm() > 1e-9) || !up.allFinite()) throw Error("relight: the up vector must be finite and non-zero");
  const Eigen::Vector3d u = up.normalized();
  const Eigen::Vector3d a = photographed - photographed.dot(u) * u, b = new_sun - new_sun.dot(u) * u;
  // A sun at the zenith has no azimuth: any move from or to it counts as none.
  if (!(a.norm() > 1e-9) || !(b.norm() > 1e-9) || !a.allFinite() || !b.allFinite()) return 1.0;
  const double azimuth_deg = std::atan2(a.cross(b).norm(), a.dot(b)) * 180.0 / 3.14159265358979323846;
  if (!(zero_weight_azimuth_deg > 0.0)) return 1.0;  // disabled
  return std::clamp(1.0 - azimuth_deg / zero_weight_azimuth_deg, 0.0, 1.0);
}

namespace {

// Separable min (erode) or max (dilate) over a (2r+1)² square. Pixels outside `domain` (and
// outside the image) are "don't care": they read as 1 for an erosion and 0 for a dilation, so
// they neither erode nor grow a shadow; they come out 0. Whole-row loops over each window offset
// on restrict pointers and local sizes, so that GCC vectorises them (a uint8_t store may alias
// anything, including a captured width: with those, the same loops ran 10x slower, measured).
template <bool kDilate>
inline uint8_t MinMax(uint8_t a, uint8_t b) {
  return kDilate ? (a > b ? a : b) : (a < b ? a : b);
}

template <bool kDilate>
void MinMaxRow(uint8_t* __restrict dst, const uint8_t* __restrict src, int w, int r) {
  if (w <= 0) return;
  std::copy(src, src + w, dst);
  for (int k = 1; k <= r; ++k) {
    for (int x = 0; x + k < w; ++x) dst[x] = MinMax<kDilate>(dst[x], src[x + k]);
    for (int x = k; x < w; ++x) dst[x] = MinMax<kDilate>(dst[x], src[x - k]);
  }
}

template <bool kDilate>
void MinMaxColumn(uint8_t* __restrict dst, const uint8_t* __restrict rows, const uint8_t* __restrict domain, int w,
                  int h, int y, int r) {
  if (w <= 0) return;
  std::copy(rows + static_cast<size_t>(y) * w, rows + static_cast<size_t>(y + 1) * w, dst);
  for (int k = std::max(0, y - r); k <= std::min(h - 1, y + r); ++k) {
    if (k == y) continue;
    const uint8_t* __restrict src = rows + static_cast<size_t>(k) * w;
    for (int x = 0; x < w; ++x) dst[x] = MinMax<kDilate>(dst[x], src[x]);
  }
  for (int x = 0; x < w; ++x) dst[x] &= domain[x];
}

template <bool kDilate>
void MinMaxFilter(const std::vector<uint8_t>& in, const std::vector<uint8_t>& domain, int w, int h, int r,
                  std::vector<uint8_t>* out, std::vector<uint8_t>& rows) {
  const size_t n = in.size();
  rows.resize(n);
  out->resize(n);
  const uint8_t* src = in.data();
  uint8_t* row_data = rows.data();
  uint8_t* out_data = out->data();
  const uint8_t* dom = domain.data();
  tbb::parallel_for(tbb::blocked_range<int>(0, h, 32), [src, dom, row_data, w, r](const tbb::blocked_range<int>& range) {
    std::vector<uint8_t> substituted(static_cast<size_t>(w));
    uint8_t* __restrict sub = substituted.data();
    for (int y = range.begin(); y < range.end(); ++y) {
      const uint8_t* __restrict a = src + static_cast<size_t>(y) * w;
      const uint8_t* __restrict m = dom + static_cast<size_t>(y) * w;
      for (int x = 0; x < w; ++x)
        sub[x] = kDilate ? static_cast<uint8_t>(a[x] & m[x]) : static_cast<uint8_t>(a[x] | (m[x] ^ 1));
      MinMaxRow<kDilate>(row_data + static_cast<size_t>(y) * w, sub, w, r);
    }
  });
  tbb::parallel_for(tbb::blocked_range<int>(0, h, 32),
                    [out_data, row_data, dom, w, h, r](const tbb::blocked_range<int>& range) {
                      for (int y = range.begin(); y < range.end(); ++y)
                        MinMaxColumn<kDilate>(out_data + static_cast<size_t>(y) * w, row_data,
                                              dom + static_cast<size_t>(y) * w, w, h, y, r);
                    });
}

// v' of pixel p from its filtered caster visibility v: relative to the photographed v when there
// is one (photo, with reference = F(ω)), 0 in attached shadow.
inline float FinalVisibility(float v, size_t p, const uint8_t* attached, const float* photo, const float* reference) {
  if (photo) v = std::clamp(photo[p] + (v - reference[p]), 0.0f, 1.0f);
  return attached[p] ? 0.0f : v;
}

// v' from the filtered cast mask, in one pass over the rows: the normalised Gaussian blur
// blur(v·m) / blur(m) of v = 1 − cast over the domain m (radius ceil(2σ); σ <= 0: no blur), then 0
// on attached pixels and, with `photo`, clamp(photo + v − reference) (the change to the photo's v).
// Each task keeps its rows' horizontal blurs in a ring of 2r + 1 rows, in cache, instead of whole
// 1-MP float images (the separate passes this replaced were memory-bound: 4 images written and read
// back). The sums run in the same order as there, so the values are the same to the bit.
void BlurredVisibility(const uint8_t* cast, const uint8_t* domain, const uint8_t* attached, int w, int h,
                       double sigma, const float* photo, const float* reference, float* out) {
  const int radius = sigma > 0.0 ? static_cast<int>(std::ceil(2.0 * sigma)) : 0;
  std::vector<float> kernel(static_cast<size_t>(2 * radius + 1));
  for (int k = -radius; k <= radius; ++k)
    kernel[static_cast<size_t>(k + radius)] =
        radius ? static_cast<float>(std::exp(-0.5 * k * k / (sigma * sigma))) : 1.0f;
  const float* kern = kernel.data();
  const int ring = 2 * radius + 1;
  tbb::parallel_for(tbb::blocked_range<int>(0, h, 16), [=](const tbb::blocked_range<int>& range) {
    std::vector<float> buffer(static_cast<size_t>(w) * (2 * ring + 4));
    float* ring_num = buffer.data();
    float* ring_den = ring_num + static_cast<size_t>(ring) * w;
    float* __restrict row_num = ring_den + static_cast<size_t>(ring) * w;  // one source row as floats
    float* __restrict row_den = row_num + w;
    float* __restrict sum_num = row_den + w;
    float* __restrict sum_den = sum_num + w;
    auto horizontal = [&](int y) {  // row y's horizontal blur into its ring slot
      const uint8_t* __restrict c = cast + static_cast<size_t>(y) * w;
      const uint8_t* __restrict m = domain + static_cast<size_t>(y) * w;
      for (int x = 0; x < w; ++x) {
        row_den[x] = m[x] ? 1.0f : 0.0f;
        row_num[x] = m[x] && !c[x] ? 1.0f : 0.0f;  // v·m, v = 1 − cast
      }
      float* __restrict hn = ring_num + static_cast<size_t>(y % ring) * w;
      float* __restrict hd = ring_den + static_cast<size_t>(y % ring) * w;
      std::fill(hn, hn + w, 0.0f);
      std::fill(hd, hd + w, 0.0f);
      for (int k = -radius; k <= radius; ++k) {
        const float weight = kern[k + radius];
        const int x0 = std::max(0, -k), x1 = std::min(w, w - k);
        for (int x = x0; x < x1; ++x) {
          hn[x] += weight * row_num[x + k];
          hd[x] += weight * row_den[x + k];
        }
      }
    };
    for (int y = std::max(0, range.begin() - radius); y < std::min(h, range.begin() + radius); ++y) horizontal(y);
    for (int y = range.begin(); y < range.end(); ++y) {
      if (y + radius < h) horizontal(y + radius);
      std::fill(sum_num, sum_num + w, 0.0f);
      std::fill(sum_den, sum_den + w, 0.0f);
      for (int k = std::max(0, y - radius); k <= std::min(h - 1, y + radius); ++k) {
        const float weight = kern[k - y + radius];
        const float* __restrict sn = ring_num + static_cast<size_t>(k % ring) * w;
        const float* __restrict sd = ring_den + static_cast<size_t>(k % ring) * w;
        for (int x = 0; x < w; ++x) {
          sum_num[x] += weight * sn[x];
          sum_den[x] += weight * sd[x];
        }
      }
      const size_t base = static_cast<size_t>(y) * w;
      for (int x = 0; x < w; ++x) {
        const size_t p = base + x;
        // den >= the pixel's own weight inside the domain, so never 0 there; guarded all the same.
        float v = cast[p] ? 0.0f : 1.0f;  // cast is 0 off the domain
        if (radius && domain[p] && sum_den[x] > 1e-12f) v = std::clamp(sum_num[x] / sum_den[x], 0.0f, 1.0f);
        out[p] = FinalVisibility(v, p, attached, photo, reference);
      }
    }
  });
}

double MillisecondsSince(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
}

double CpuMillisecondsSince(std::clock_t start) {
  return 1000.0 * static_cast<double>(std::clock() - start) / CLOCKS_PER_SEC;
}

}  // namespace

NewSunVisibility::NewSunVisibility(const Camera& camera, const PixelLighting& lighting, const RayTracer& proxy,
                                   const Mesh& caster, const Mask& shadow_mask, const Eigen::Vector3d& original_sun,
                                   const Eigen::Vector3d& up, const NewSunOptions& options)
    : width_(camera.width()),
      height_(camera.height()),
      options_(options),
      workspace_(std::make_unique<Workspace>()) {
  const int w = width_, h = height_;
  CheckSize("covered mask", lighting.covered.width(), lighting.covered.height(), lighting.covered.channels(), w, h, 1);
  CheckSize("position map", lighting.position_world.width(), lighting.position_world.height(),
            lighting.position_world.channels(), w, h, 3);
  CheckSize("normal map", lighting.normal_world.width(), lighting.normal_world.height(),
            lighting.normal_world.channels(), w, h, 3);
  if (!(up.norm() > 1e-9) || !up.allFinite()) throw Error("relight: the up vector must be finite and non-zero");
  CheckSize("shadow mask", shadow_mask.width(), shadow_mask.height(), shadow_mask.channels(), w, h, 1);
  if (caster.triangle_count() > 0) ValidateMesh(caster, "caster");
  up_ = up.normalized();
  const Eigen::Vector3d sun = CheckedSun(original_sun, up_, "relight (original sun)");
  original_sun_ = sun;
  const float offset = static_cast<float>(options.ray_offset * BboxDiagonal(proxy.mesh()));

  covered_ = lighting.covered;
  const size_t n_pixels = static_cast<size_t>(w) * h;
  origins_ = Points3f::Zero(static_cast<Eigen::Index>(n_pixels), 3);
  normals_ = Points3f::Zero(static_cast<Eigen::Index>(n_pixels), 3);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      if (!covered_.at(x, y)) continue;
      const Vec3f p = Pixel3(lighting.position_world, x, y), n = Pixel3(lighting.normal_world, x, y);
      if (!p.allFinite() || !n.allFinite())
        throw Error(Format("relight: non-finite position or normal at covered pixel (", x, ", ", y, ")"));
      const Eigen::Index i = static_cast<Eigen::Index>(y) * w + x;
      origins_.row(i) = (p + offset * n).transpose();
      normals_.row(i) = n.transpose();
    }

  // Which proxy triangles the view has data about: trace their original-sun shadow (from the
  // vertices, pulled 5 % towards the centroid so the ray leaves the triangle, and the centroid).
  const Mesh& mesh = proxy.mesh();
  const size_t n_tri = mesh.triangle_count();
  constexpr int kSamples = 4;
  RayBatch rays;
  rays.origins.resize(static_cast<Eigen::Index>(n_tri * kSamples), 3);
  rays.directions.resize(rays.origins.rows(), 3);
  rays.t_near = 2.0f * offset;
  const Vec3f down = -sun.cast<float>();
  for (size_t t = 0; t < n_tri; ++t) {
    const Eigen::Index ti = static_cast<Eigen::Index>(t);
    const Vec3f a = mesh.vertices.row(mesh.triangles(ti, 0)).transpose();
    const Vec3f b = mesh.vertices.row(mesh.triangles(ti, 1)).transpose();
    const Vec3f c = mesh.vertices.row(mesh.triangles(ti, 2)).transpose();
    const Vec3f centroid = (a + b + c) / 3.0f;
    const Vec3f samples[kSamples] = {0.95f * a + 0.05f * centroid, 0.95f * b + 0.05f * centroid,
                                     0.95f * c + 0.05f * centroid, centroid};
    for (int k = 0; k < kSamples; ++k) {
      rays.origins.row(ti * kSamples + k) = samples[k].transpose();
      rays.directions.row(ti * kSamples + k) = down.transpose();
    }
  }
  // The receiver is the first surface facing the sun: hits on surfaces facing away (the inside of
  // the solid the sample belongs to, a back face) are passed through, up to kMaxCrossings times.
  constexpr int kMaxCrossings = 8;
  std::vector<float> receiver_t(static_cast<size_t>(rays.origins.rows()), std::numeric_limits<float>::infinity());
  {
    std::vector<size_t> pending(receiver_t.size());
    for (size_t i = 0; i < pending.size(); ++i) pending[i] = i;
    std::vector<float> travelled(receiver_t.size(), 0.0f);
    RayBatch batch = rays;
    for (int crossing = 0; crossing < kMaxCrossings && !pending.empty(); ++crossing) {
      const HitBatch hits = proxy.Intersect(batch);
      std::vector<size_t> next;
      for (size_t j = 0; j < pending.size(); ++j) {
        if (!std::isfinite(hits.t[j])) continue;  // the shadow falls into the void
        const size_t i = pending[j];
        const Vec3f n = proxy.triangle_normals().row(hits.triangle[j]).transpose();
        travelled[i] += hits.t[j];
        if (n.dot(-down) > 0.0f) {
          receiver_t[i] = travelled[i];
        } else {
          next.push_back(i);
        }
      }
      batch.origins.resize(static_cast<Eigen::Index>(next.size()), 3);
      batch.directions.resize(batch.origins.rows(), 3);
      for (size_t j = 0; j < next.size(); ++j) {
        batch.origins.row(static_cast<Eigen::Index>(j)) =
            rays.origins.row(static_cast<Eigen::Index>(next[j])) + travelled[next[j]] * down.transpose();
        batch.directions.row(static_cast<Eigen::Index>(j)) = down.transpose();
      }
      pending = std::move(next);
    }
  }
  const Eigen::Matrix3d rotation = camera.camera_from_world_rotation();
  const Eigen::Vector3d translation = camera.camera_from_world_translation();
  const double focal = std::max(camera.focal_x(), 1e-9);
  std::vector<uint8_t> observed_flags(n_tri, 0);
  for (size_t t = 0; t < n_tri; ++t) {
    bool observed = false;
    for (int k = 0; k < kSamples && !observed; ++k) {
      const size_t i = t * kSamples + k;
      if (!std::isfinite(receiver_t[i])) continue;  // into the void (or through too many surfaces)
      const Eigen::Vector3d receiver =
          (rays.origins.row(static_cast<Eigen::Index>(i)).transpose() + receiver_t[i] * down).cast<double>();
      const double z = (rotation * receiver + translation).z();
      const auto pixel = camera.ImageFromWorld(receiver);
      if (!pixel || !(z > 0.0)) continue;
      const int px = static_cast<int>(std::floor(pixel->x())), py = static_cast<int>(std::floor(pixel->y()));
      if (px < 0 || py < 0 || px >= w || py >= h || !covered_.at(px, py)) continue;
      const Eigen::Vector3d seen = Pixel3(lighting.position_world, px, py).cast<double>();
      // Depth-consistent with the view's own point there (else the receiver is hidden from the view),
      // and facing the sun (a shadow on a surface in attached shadow says nothing).
      const double tolerance = options.observed_depth_tolerance * z + 2.0 * z / focal;
      observed = (seen - receiver).norm() <= tolerance && Pixel3(lighting.normal_world, px, py).dot(-down) > 0.0f;
    }
    observed_flags[t] = observed ? 1 : 0;
  }

  // Lit pixels' original-sun rays against the proxy: the triangles they hit contradict the view.
  std::vector<int> lit_hits(n_tri, 0);
  if (options.proxy_shadow == ProxyShadow::kUncontradicted)
    lit_hits = ProxyLitCrossings(lighting, shadow_mask, proxy, sun, options.ray_offset);
  std::vector<Eigen::Vector3i> unobserved;
  for (size_t t = 0; t < n_tri; ++t) {
    bool shadows = false;
    switch (options.proxy_shadow) {
      case ProxyShadow::kUncontradicted: shadows = lit_hits[t] <= options.max_lit_hits; break;
      case ProxyShadow::kWithoutData: shadows = !observed_flags[t]; break;
      case ProxyShadow::kAll: shadows = true; break;
      case ProxyShadow::kNone: shadows = false; break;
    }
    if (shadows) unobserved.emplace_back(mesh.triangles.row(static_cast<Eigen::Index>(t)).transpose());
  }
  unobserved_triangles_ = unobserved.size();

  // One scene: the caster, then the shadowing proxy triangles (their vertices after the caster's).
  if (caster.triangle_count() + unobserved.size() > 0) {
    Mesh scene;
    const Eigen::Index nc = caster.vertices.rows();
    scene.vertices.resize(nc + mesh.vertices.rows(), 3);
    scene.vertices << caster.vertices, mesh.vertices;
    scene.triangles.resize(static_cast<Eigen::Index>(caster.triangle_count() + unobserved.size()), 3);
    scene.triangles.topRows(caster.triangles.rows()) = caster.triangles;
    for (size_t t = 0; t < unobserved.size(); ++t)
      scene.triangles.row(caster.triangles.rows() + static_cast<Eigen::Index>(t)) =
          (unobserved[t].array() + static_cast<int32_t>(nc)).matrix().transpose();
    shadow_scene_ = std::make_unique<RayTracer>(scene, "relight shadow scene (caster + proxy)");
  }
}

// Buffers Compute() reuses from call to call: fresh 1-MP buffers cost their page faults every
// call (about as much as the filtering itself, measured), and the Blender handler calls it on
// every sun change. The mutex makes concurrent Compute() calls safe (they serialise).
struct NewSunVisibility::Workspace {
  std::mutex mutex;
  std::vector<uint8_t> domain, attached, cast, tmp, rows;
  std::vector<uint8_t> coarse, uniform;  // TraceCast's blocks
  std::vector<uint8_t> proxy_cast;       // the blended proxy's cast shadow
  std::vector<int> block_x, block_y;     // each column's / row's block
};

NewSunVisibility::~NewSunVisibility() = default;

void NewSunVisibility::BlendWithProxy(std::shared_ptr<const RayTracer> proxy, double zero_weight_azimuth_deg) {
  SUNSHIFT_CHECK(proxy != nullptr);
  blend_proxy_ = std::move(proxy);
  blend_zero_azimuth_deg_ = zero_weight_azimuth_deg;
}

void NewSunVisibility::SetPhotographedVisibility(const Image& visibility, const Eigen::Vector3d& original_sun) {
  CheckSize("photographed visibility", visibility.width(), visibility.height(), visibility.channels(), width_,
            height_, 1);
  for (const float x : visibility.values())
    if (!std::isfinite(x)) throw Error("relight: the photographed visibility has a non-finite value");
  photographed_ = Image();  // F(ω) itself is absolute
  Image filtered;
  Compute(original_sun, &filtered);
  // F without the attached-shadow zeroing: attached pixels take v' = 0 anyway.
  photographed_filtered_ = filtered;
  photographed_ = visibility;
  for (float& x : photographed_.values()) x = std::clamp(x, 0.0f, 1.0f);
}

// Cast shadow on the domain pixels, coarse to fine: one ray per block of stride × stride pixels
// (its top-left pixel); the block takes that answer when the (2 margin + 1)² blocks around it all
// gave it, else every domain pixel of the block is traced. Only shadow detail smaller than a block
// that falls between the samples of a uniform neighbourhood can be missed: the opening after it
// removes shadows thinner than 2r + 1 = 3 pixels anyway, but the caster sheet's speckled rim,
// which the closing joins into blobs of a few pixels, is such detail (measured: a margin of 1 block
// lost up to 0.13 % of a 320x240 view's pixels to it, a margin of 2 blocks 0.02 %; caster_bench
// compares with tracing every pixel). Rays go as 16-ray packets over 4 × 4 tiles (of samples in
// the coarse pass, of pixels in the fine one). Each pixel's answer depends on its own rays only:
// the result does not depend on the thread count.
void NewSunVisibility::TraceCast(const RayTracer& scene, const Vec3f& omega, std::vector<uint8_t>* cast_out,
                                 size_t* rays_out) const {
  Workspace& ws = *workspace_;
  const int w = width_, h = height_;
  const int s = std::max(options_.trace_stride, 1);
  const int bw = (w + s - 1) / s, bh = (h + s - 1) / s;
  const uint8_t* domain = ws.domain.data();
  uint8_t* cast = cast_out->data();
  const float* origin = origins_.data();
  // Traces the pixels pixel(k) (-1: none) of one packet; returns the blocked bits.
  auto trace = [&](auto&& pixel, size_t* rays) {
    RayPacket16 packet;
    int any = 0;
    for (int k = 0; k < RayPacket16::kSize; ++k) {
      const long p = pixel(k);
      packet.valid[k] = p >= 0 ? -1 : 0;
      const float* o = origin + 3 * (p >= 0 ? p : 0);
      packet.org_x[k] = o[0];
      packet.org_y[k] = o[1];
      packet.org_z[k] = o[2];
      any += p >= 0;
    }
    *rays += static_cast<size_t>(any);
    return any ? scene.OccludedPacket(packet, omega) : 0u;
  };
  std::atomic<size_t> rays{0};

  // Coarse pass: coarse[b] = 0 lit, 1 cast, 2 no sample (the block's top-left pixel is off the domain).
  std::vector<uint8_t>& coarse = ws.coarse;
  coarse.assign(static_cast<size_t>(bw) * bh, 2);
  const int tiles_x = (bw + 3) / 4, tiles_y = (bh + 3) / 4;
  tbb::parallel_for(tbb::blocked_range<int>(0, tiles_x * tiles_y, 16), [&](const tbb::blocked_range<int>& range) {
    size_t local_rays = 0;
    for (int tile = range.begin(); tile < range.end(); ++tile) {
      const int bx0 = (tile % tiles_x) * 4, by0 = (tile / tiles_x) * 4;
      auto block = [&](int k) -> long {
        const int bx = bx0 + (k & 3), by = by0 + (k >> 2);
        if (bx >= bw || by >= bh) return -1;
        const long p = static_cast<long>(by) * s * w + static_cast<long>(bx) * s;
        return domain[p] ? p : -1;
      };
      const uint32_t blocked = trace(block, &local_rays);
      for (int k = 0; k < RayPacket16::kSize; ++k)
        if (block(k) >= 0) coarse[static_cast<size_t>(by0 + (k >> 2)) * bw + bx0 + (k & 3)] = (blocked >> k) & 1u;
    }
    rays += local_rays;
  });
  scene.ThrowIfDeviceError();
  if (s == 1) {
    for (size_t b = 0; b < coarse.size(); ++b) cast[b] = coarse[b] == 1;
    *rays_out = rays.load();
    return;
  }

  // A block is uniform when it and the blocks within trace_margin of it (inside the image) all have
  // its sample.
  const int kRing = std::max(options_.trace_margin, 1);
  std::vector<uint8_t>& uniform = ws.uniform;
  uniform.resize(coarse.size());
  tbb::parallel_for(tbb::blocked_range<int>(0, bh, 16), [&](const tbb::blocked_range<int>& range) {
    for (int by = range.begin(); by < range.end(); ++by)
      for (int bx = 0; bx < bw; ++bx) {
        const uint8_t own = coarse[static_cast<size_t>(by) * bw + bx];
        bool same = own != 2;
        for (int y = std::max(by - kRing, 0); same && y <= std::min(by + kRing, bh - 1); ++y)
          for (int x = std::max(bx - kRing, 0); same && x <= std::min(bx + kRing, bw - 1); ++x)
            same = coarse[static_cast<size_t>(y) * bw + x] == own;
        uniform[static_cast<size_t>(by) * bw + bx] = same;
      }
  });

  // Fine pass, one row of 4 × 4 pixel tiles per task: uniform blocks fill in; the other domain
  // pixels (but the block's sample, which keeps its coarse answer) are listed in tile order and
  // traced 16 at a time, so that packets are full and their rays neighbours.
  std::vector<int>& block_x = ws.block_x;
  std::vector<int>& block_y = ws.block_y;
  block_x.resize(static_cast<size_t>(w));
  block_y.resize(static_cast<size_t>(h));
  for (int x = 0; x < w; ++x) block_x[static_cast<size_t>(x)] = x / s;
  for (int y = 0; y < h; ++y) block_y[static_cast<size_t>(y)] = y / s;
  const int tile_rows = (h + 3) / 4;
  tbb::parallel_for(tbb::blocked_range<int>(0, tile_rows, 2), [&](const tbb::blocked_range<int>& range) {
    std::vector<long> pending;
    size_t local_rays = 0;
    for (int ty = range.begin(); ty < range.end(); ++ty) {
      pending.clear();
      const int y0 = 4 * ty, y1 = std::min(h, y0 + 4);
      for (int x0 = 0; x0 < w; x0 += 4) {
        const int x1 = std::min(w, x0 + 4);
        for (int y = y0; y < y1; ++y) {
          const int by = block_y[static_cast<size_t>(y)];
          const bool sample_row = by * s == y;
          for (int x = x0; x < x1; ++x) {
            const long p = static_cast<long>(y) * w + x;
            if (!domain[p]) continue;
            const int bx = block_x[static_cast<size_t>(x)];
            const size_t b = static_cast<size_t>(by) * bw + bx;
            if (uniform[b] || (sample_row && bx * s == x))
              cast[p] = coarse[b] == 1;
            else
              pending.push_back(p);
          }
        }
      }
      for (size_t first = 0; first < pending.size(); first += RayPacket16::kSize) {
        const size_t count = std::min<size_t>(RayPacket16::kSize, pending.size() - first);
        const uint32_t blocked =
            trace([&](int k) { return static_cast<size_t>(k) < count ? pending[first + k] : -1L; }, &local_rays);
        for (size_t k = 0; k < count; ++k) cast[pending[first + k]] = (blocked >> k) & 1u;
      }
    }
    rays += local_rays;
  });
  scene.ThrowIfDeviceError();
  *rays_out = rays.load();
}

Image NewSunVisibility::Compute(const Eigen::Vector3d& sun_direction, NewSunStats* stats) const {
  Image out;
  Compute(sun_direction, &out, stats);
  return out;
}

void NewSunVisibility::Compute(const Eigen::Vector3d& sun_direction, Image* out, NewSunStats* stats) const {
  const Vec3f omega = CheckedSun(sun_direction, up_, "relight").cast<float>();
  const int w = width_, h = height_;
  const size_t n = static_cast<size_t>(w) * h;
  std::lock_guard<std::mutex> lock(workspace_->mutex);
  Workspace& ws = *workspace_;
  NewSunStats local;
  auto start = std::chrono::steady_clock::now();
  std::clock_t cpu_start = std::clock();

  // Attached shadow, and the domain where cast shadow is computed and filtered.
  std::vector<uint8_t>&domain = ws.domain, &attached = ws.attached, &cast = ws.cast;
  domain.resize(n);
  attached.resize(n);
  cast.resize(n);
  {
    // Local restrict pointers and values: a uint8_t store may alias anything (vectorisation).
    const uint8_t* __restrict covered = covered_.values().data();
    const float* __restrict normal = normals_.data();
    uint8_t* __restrict in_domain = domain.data();
    uint8_t* __restrict in_attached = attached.data();
    uint8_t* __restrict in_cast = cast.data();
    const float ox = omega.x(), oy = omega.y(), oz = omega.z();
    tbb::parallel_for(tbb::blocked_range<size_t>(0, n, 65536), [=](const tbb::blocked_range<size_t>& range) {
      for (size_t p = range.begin(); p < range.end(); ++p) {
        const float cosine = normal[3 * p] * ox + normal[3 * p + 1] * oy + normal[3 * p + 2] * oz;
        // The layers' grazing bound (kGrazingSunCosine): a pixel they call attached at ω is attached
        // here too, so F(ω) = 0 there and a new sun that lights it gives v' = F(ω'), not v + F(ω') − 1.
        const uint8_t facing = covered[p] & static_cast<uint8_t>(cosine > kGrazingSunCosine);
        in_domain[p] = facing;
        in_attached[p] = covered[p] & (facing ^ 1);
        in_cast[p] = 0;
      }
    });
  }
  // The proxy blend's weight α (CasterWeight): at α = 0 (a turn of blend_zero_azimuth_deg_ or
  // more) the blend below multiplies the caster's v' by 0, so its rays, morphology and blur are
  // skipped and v' is the proxy's alone, to the bit.
  local.caster_weight = blend_proxy_ ? CasterWeight(original_sun_, sun_direction, up_, blend_zero_azimuth_deg_) : 1.0;
  const bool caster_counts = local.caster_weight > 0.0;
  if (shadow_scene_ && caster_counts) TraceCast(*shadow_scene_, omega, &cast, &local.rays);
  for (size_t p = 0; p < n; ++p) {
    local.domain_pixels += domain[p];
    local.attached_pixels += attached[p];
    local.cast_pixels += cast[p];
  }
  local.rays_ms = MillisecondsSince(start);
  local.rays_cpu_ms = CpuMillisecondsSince(cpu_start);

  // Closing (fills holes between disconnected caster triangles) then opening (removes specks).
  start = std::chrono::steady_clock::now();
  cpu_start = std::clock();
  const int r = std::max(options_.morphology_radius, 0);
  if (r > 0 && caster_counts) {
    std::vector<uint8_t>& tmp = ws.tmp;
    MinMaxFilter</*dilate=*/true>(cast, domain, w, h, r, &tmp, ws.rows);
    MinMaxFilter</*dilate=*/false>(tmp, domain, w, h, r, &cast, ws.rows);
    MinMaxFilter</*dilate=*/false>(cast, domain, w, h, r, &tmp, ws.rows);
    MinMaxFilter</*dilate=*/true>(tmp, domain, w, h, r, &cast, ws.rows);
  }
  for (size_t p = 0; p < n; ++p) local.shadow_pixels += cast[p];
  local.morphology_ms = MillisecondsSince(start);
  local.morphology_cpu_ms = CpuMillisecondsSince(cpu_start);

  start = std::chrono::steady_clock::now();
  cpu_start = std::clock();
  if (out->width() != w || out->height() != h || out->channels() != 1) out->Resize(w, h, 1);
  const float* photo = photographed_.empty() ? nullptr : photographed_.data();
  const float* reference = photographed_.empty() ? nullptr : photographed_filtered_.data();
  if (caster_counts) {
    BlurredVisibility(cast.data(), domain.data(), attached.data(), w, h, options_.blur_sigma_px, photo, reference,
                      out->data());
  } else {
    // What BlurredVisibility gives off the domain (where cast is 0); the blend sets the domain.
    float* v = out->data();
    const uint8_t* dom = domain.data();
    const uint8_t* att = attached.data();
    tbb::parallel_for(tbb::blocked_range<size_t>(0, n, 65536), [=](const tbb::blocked_range<size_t>& range) {
      for (size_t p = range.begin(); p < range.end(); ++p) v[p] = dom[p] ? 1.0f : FinalVisibility(1.0f, p, att, photo, reference);
    });
  }
  local.blur_ms = MillisecondsSince(start);
  local.blur_cpu_ms = CpuMillisecondsSince(cpu_start);

  // The proxy's own shadow, blended in as the sun turns in azimuth, traced coarse to fine like the
  // caster's. A proxy weight under 1e-3 moves v' by less than an 8-bit step.
  if (local.caster_weight < 1.0 - 1e-3) {
    start = std::chrono::steady_clock::now();
    cpu_start = std::clock();
    std::vector<uint8_t>& proxy_cast = ws.proxy_cast;
    proxy_cast.assign(n, 0);
    TraceCast(*blend_proxy_, omega, &proxy_cast, &local.proxy_rays);
    const float alpha = static_cast<float>(local.caster_weight);
    float* v = out->data();
    const uint8_t* dom = domain.data();
    const uint8_t* blocked = proxy_cast.data();
    tbb::parallel_for(tbb::blocked_range<size_t>(0, n, 65536), [=](const tbb::blocked_range<size_t>& range) {
      for (size_t p = range.begin(); p < range.end(); ++p)
        if (dom[p]) v[p] = alpha * v[p] + (1.0f - alpha) * (blocked[p] ? 0.0f : 1.0f);  // off the domain: equal
    });
    local.proxy_ms = MillisecondsSince(start);
    local.proxy_cpu_ms = CpuMillisecondsSince(cpu_start);
  }
  if (stats) *stats = local;
}

}  // namespace sunshift
