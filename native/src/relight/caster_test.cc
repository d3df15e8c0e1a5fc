#include "relight/caster.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <functional>

#include "core/error.h"
#include "geometry/view_maps.h"
#include "lighting/gather.h"
#include "testing/look_at.h"
#include "testing/sun.h"

namespace sunshift {
namespace {

using testing::LookAt;

// These tests lay the box out by the mathematical azimuth, counter-clockwise from +x.
Eigen::Vector3d SunFrom(double azimuth_deg, double elevation_deg) {
  return testing::Sun(elevation_deg, 90.0 - azimuth_deg);
}

// The ground square [-s, s]^2 at z = 0.
Mesh Plane(float s) {
  Mesh mesh;
  mesh.vertices.resize(4, 3);
  mesh.vertices << -s, -s, 0, s, -s, 0, s, s, 0, -s, s, 0;
  mesh.triangles.resize(2, 3);
  mesh.triangles << 0, 1, 2, 0, 2, 3;
  return mesh;
}

struct Box {
  Eigen::Vector3d lo{-0.5, -0.5, 0.0}, hi{0.5, 0.5, 1.0};
  // Does the ray p + s ω, s > 0, pass through the box (slab test)?
  bool Shadows(const Eigen::Vector3d& p, const Eigen::Vector3d& omega) const {
    double near = 1e-9, far = std::numeric_limits<double>::infinity();
    for (int a = 0; a < 3; ++a) {
      if (std::abs(omega[a]) < 1e-12) {
        if (p[a] < lo[a] || p[a] > hi[a]) return false;
        continue;
      }
      double t0 = (lo[a] - p[a]) / omega[a], t1 = (hi[a] - p[a]) / omega[a];
      if (t0 > t1) std::swap(t0, t1);
      near = std::max(near, t0);
      far = std::min(far, t1);
    }
    return near < far;
  }
  Mesh AddTo(const Mesh& base) const {
    Mesh mesh = base;
    const Eigen::Index v0 = mesh.vertices.rows(), t0 = mesh.triangles.rows();
    mesh.vertices.conservativeResize(v0 + 8, 3);
    for (int i = 0; i < 8; ++i)
      mesh.vertices.row(v0 + i) << static_cast<float>(i & 1 ? hi.x() : lo.x()),
          static_cast<float>(i & 2 ? hi.y() : lo.y()), static_cast<float>(i & 4 ? hi.z() : lo.z());
    const int quads[6][4] = {{0, 2, 3, 1}, {4, 5, 7, 6}, {0, 1, 5, 4}, {2, 6, 7, 3}, {0, 4, 6, 2}, {1, 3, 7, 5}};
    mesh.triangles.conservativeResize(t0 + 12, 3);
    for (int q = 0; q < 6; ++q) {
      const auto& k = quads[q];
      mesh.triangles.row(t0 + 2 * q) << v0 + k[0], v0 + k[1], v0 + k[2];
      mesh.triangles.row(t0 + 2 * q + 1) << v0 + k[0], v0 + k[2], v0 + k[3];
    }
    return mesh;
  }
};

// A view of the proxy: what SplatVertexLighting gives (shadings unused here).
struct Scene {
  Camera camera;
  RayTracer tracer;
  PixelLighting lighting;
  Scene(const Camera& c, const Mesh& proxy, const Eigen::Vector3d& sun) : camera(c), tracer(proxy) {
    const ViewMaps maps = RenderViewMaps(tracer, camera);
    VertexIrradiance irradiance;
    irradiance.sky_shading = Points3f::Zero(static_cast<Eigen::Index>(proxy.vertex_count()), 3);
    irradiance.indirect_shading = irradiance.sky_shading;
    PixelLightingOptions options;
    options.smooth_normals = false;  // flat faces: the box's corners would average its normals
    lighting = SplatVertexLighting(tracer, camera, maps, VertexNormals(proxy), irradiance, sun, options);
  }
  Eigen::Vector3d Point(int x, int y) const {
    return Eigen::Map<const Eigen::Vector3f>(lighting.position_world.pixel(x, y)).cast<double>();
  }
  bool OnGround(int x, int y) const { return lighting.covered.at(x, y) && std::abs(Point(x, y).z()) < 1e-4; }
  // 0 where `shadowed` says the ground pixel is in shadow, 1 elsewhere.
  Image VisibilityWhere(const std::function<bool(int, int)>& shadowed) const {
    Image v(camera.width(), camera.height(), 1, 1.0f);
    for (int y = 0; y < camera.height(); ++y)
      for (int x = 0; x < camera.width(); ++x)
        if (lighting.covered.at(x, y) && shadowed(x, y)) v.at(x, y) = 0.0f;
    return v;
  }
  Image BoxVisibility(const Box& box, const Eigen::Vector3d& sun) const {
    return VisibilityWhere([&](int x, int y) { return OnGround(x, y) && box.Shadows(Point(x, y), sun); });
  }
  // IoU of (v' < 0.5) against the analytic box shadow, over ground pixels.
  double BoxIoU(const Image& visibility, const Box& box, const Eigen::Vector3d& sun) const {
    size_t both = 0, either = 0;
    for (int y = 0; y < camera.height(); ++y)
      for (int x = 0; x < camera.width(); ++x) {
        if (!OnGround(x, y)) continue;
        const bool truth = box.Shadows(Point(x, y), sun), ours = visibility.at(x, y) < 0.5f;
        both += truth && ours;
        either += truth || ours;
      }
    return either ? static_cast<double>(both) / either : 1.0;
  }
};

Image Unlabelled(const Camera& c) { return Image(c.width(), c.height(), 1, 0.5f); }

bool AllFiniteIn01(const Image& v) {
  for (const float x : v.values())
    if (!std::isfinite(x) || x < 0.0f || x > 1.0f) return false;
  return true;
}

const Eigen::Vector3d kSun = SunFrom(225.0, 40.0);  // from -x -y: the box shadow falls to +x +y
Camera ObliqueCamera() { return LookAt({3.0, -7.0, 6.0}, {0.6, 0.6, 0.0}, 480, 360, 520.0); }

// The setup most tests share: the oblique camera over `proxy` at `sun`, the analytic shadow of the
// unit box as the photographed visibility (a test may change it before Build), no labels.
struct BoxShadowView : Scene {
  Box box;
  Eigen::Vector3d sun;
  Image labels;
  Image visibility;
  explicit BoxShadowView(const Mesh& proxy, const Eigen::Vector3d& sun_direction = kSun)
      : Scene(ObliqueCamera(), proxy, sun_direction), sun(sun_direction), labels(Unlabelled(camera)),
        visibility(BoxVisibility(box, sun_direction)) {}
  CasterInput Input() const { return {camera, lighting, visibility, labels, tracer, sun}; }
  ViewCaster Build(const CasterOptions& options = {}) const { return BuildViewCaster(Input(), options); }
  // v' from `caster` for new suns, relative to this view's sun.
  NewSunVisibility Relighter(const ViewCaster& caster, const NewSunOptions& options = {}) const {
    return NewSunVisibility(camera, lighting, tracer, caster.mesh, caster.shadow_mask, sun, Eigen::Vector3d::UnitZ(),
                            options);
  }
};

// The issue-6 test: the proxy is the ground alone (the box is missing from it, as a thin structure
// MVS dropped), the shadow mask is the analytic box shadow.
TEST(Caster, BoxMissingFromProxyReproducesAndMovesItsShadow) {
  const BoxShadowView scene(Plane(20.0f));
  const Box& box = scene.box;
  const Image& visibility = scene.visibility;
  const ViewCaster caster = scene.Build();
  const CasterCounts& c = caster.counts;
  EXPECT_GT(c.shadow_pixels, 3000u);
  EXPECT_EQ(c.proxy_hits, 0u);  // nothing above the ground
  EXPECT_EQ(c.clusters, 1u);
  EXPECT_EQ(c.clusters_standing, 1u);
  EXPECT_EQ(c.filled_standing, c.shadow_pixels);
  EXPECT_EQ(c.pixels_moved_to_light, 0u);
  EXPECT_GT(caster.mesh.triangle_count(), c.shadow_pixels);  // ~2 per shadow pixel plus the ring

  const NewSunVisibility relight = scene.Relighter(caster);
  const Image same = relight.Compute(kSun);
  ASSERT_TRUE(AllFiniteIn01(same));
  EXPECT_GE(scene.BoxIoU(same, box, kSun), 0.98);
  std::printf("[ measured ] original sun IoU %.4f\n", scene.BoxIoU(same, box, kSun));
  for (const double daz : {-10.0, 10.0}) {
    const Eigen::Vector3d moved = SunFrom(225.0 + daz, 40.0);
    const double iou = scene.BoxIoU(relight.Compute(moved), box, moved);
    std::printf("[ measured ] azimuth %+.0f: caster IoU %.4f, unmoved shadow IoU %.4f\n", daz, iou,
                scene.BoxIoU(visibility, box, moved));
    EXPECT_GE(iou, 0.9) << "azimuth " << daz;
    // The caster must beat leaving the shadow where it was.
    EXPECT_GT(iou, scene.BoxIoU(visibility, box, moved) + 0.03) << "azimuth " << daz;
  }
  for (const double del : {-10.0, 10.0}) {
    const Eigen::Vector3d moved = SunFrom(225.0, 40.0 + del);
    const double iou = scene.BoxIoU(relight.Compute(moved), box, moved);
    EXPECT_GE(iou, 0.9) << "elevation " << del;
    std::printf("[ measured ] elevation %+.0f: caster IoU %.4f, unmoved shadow IoU %.4f\n", del, iou,
                scene.BoxIoU(visibility, box, moved));
  }
}

// Thesis §4.1.2 as written: a cluster with < 30 % proxy hits goes to light.
TEST(Caster, UnsupportedClusterGoesToLightWhenAsked) {
  const BoxShadowView scene(Plane(20.0f));
  CasterOptions options;
  options.unsupported_clusters = UnsupportedClusters::kToLight;
  const ViewCaster caster = scene.Build(options);
  EXPECT_EQ(caster.counts.clusters_removed_unsupported, 1u);
  EXPECT_EQ(caster.counts.pixels_moved_to_light, caster.counts.shadow_pixels);
  EXPECT_EQ(caster.mesh.triangle_count(), 0u);
  size_t moved = 0;
  for (const uint8_t m : caster.moved_to_light.values()) moved += m;
  EXPECT_EQ(moved, caster.counts.shadow_pixels);
  // No caster, and the ground casts nothing: the new sun sees no shadow (no crash, finite).
  const NewSunVisibility relight = scene.Relighter(caster);
  const Image v = relight.Compute(SunFrom(235.0, 40.0));
  ASSERT_TRUE(AllFiniteIn01(v));
  for (const float x : v.values()) ASSERT_EQ(x, 1.0f);
}

// With the box in the proxy, distances come from proxy hits (and the nearest fill elsewhere).
TEST(Caster, BoxInProxyUsesProxyDistances) {
  const BoxShadowView scene(Box().AddTo(Plane(20.0f)));
  const Box& box = scene.box;
  const ViewCaster caster = scene.Build();
  EXPECT_GT(caster.counts.proxy_hits, caster.counts.shadow_pixels * 95 / 100);
  EXPECT_EQ(caster.counts.proxy_hits + caster.counts.filled_nearest, caster.counts.shadow_pixels);
  EXPECT_EQ(caster.counts.clusters_standing, 0u);
  const NewSunVisibility relight = scene.Relighter(caster);
  EXPECT_GE(scene.BoxIoU(relight.Compute(kSun), box, kSun), 0.98);
  const Eigen::Vector3d moved = SunFrom(235.0, 40.0);
  EXPECT_GE(scene.BoxIoU(relight.Compute(moved), box, moved), 0.9);
}

// Lit-pixel rays carve the caster (thesis: more than ε = 3 hits removes a triangle). In one view a
// lit ray can only cross the sheet where the sheet joins pixels across a depth discontinuity: here
// the box is in the proxy and hides part of its own shadow, so ground-shadow pixels far behind sit
// next to the lit box top in the image. With the depth-jump rule off, the triangles joining them
// hang over the box top, and the lit box-top rays must remove them.
size_t LitRaysBlocked(const Scene& scene, const Mesh& caster, const Eigen::Vector3d& sun) {
  if (caster.triangle_count() == 0) return 0;
  const RayTracer sheet(caster);
  const Mesh& proxy = scene.tracer.mesh();
  const float offset = 1e-4f * (proxy.vertices.colwise().maxCoeff() - proxy.vertices.colwise().minCoeff()).norm();
  std::vector<Eigen::Vector3f> origins;
  for (int y = 0; y < scene.camera.height(); ++y)
    for (int x = 0; x < scene.camera.width(); ++x) {
      const Eigen::Vector3f p = Eigen::Map<const Eigen::Vector3f>(scene.lighting.position_world.pixel(x, y));
      const Eigen::Vector3f n = Eigen::Map<const Eigen::Vector3f>(scene.lighting.normal_world.pixel(x, y));
      if (scene.lighting.covered.at(x, y) && n.dot(sun.cast<float>()) > 0 && scene.lighting.visibility.at(x, y) > 0.5f)
        origins.push_back(p + offset * n);
    }
  size_t blocked = 0;
  for (const uint8_t b : sheet.Occluded(ParallelRays(origins, sun.cast<float>()))) blocked += b;
  return blocked;
}

TEST(Caster, LitRaysRemoveTrianglesTheyHit) {
  const BoxShadowView scene(Box().AddTo(Plane(20.0f)));
  const Box& box = scene.box;
  CasterOptions options;
  options.max_depth_jump = 1e9;  // let triangles span the box's silhouette
  options.max_lit_hits = 1 << 30;
  const ViewCaster uncarved = scene.Build(options);
  options.max_lit_hits = 3;
  const ViewCaster carved = scene.Build(options);
  EXPECT_EQ(uncarved.counts.triangles_removed_lit, 0u);
  EXPECT_GT(carved.counts.triangles_removed_lit, 0u);
  EXPECT_EQ(carved.counts.triangles_built - carved.counts.triangles_removed_lit, carved.mesh.triangle_count());
  // The proxy's lit pixels (the truth here) are blocked far less once carved.
  const size_t before = LitRaysBlocked(scene, uncarved.mesh, kSun), after = LitRaysBlocked(scene, carved.mesh, kSun);
  EXPECT_GT(before, 20u);
  EXPECT_LT(after, before);
  const NewSunVisibility relight = scene.Relighter(carved);
  EXPECT_GE(scene.BoxIoU(relight.Compute(kSun), box, kSun), 0.97);
}

// Fusion: view A labels a dark patch of ground as shadow (a mislabelled dark material), view B sees
// it lit. A's caster moves the patch like a shadow; fused with B's lit rays, it is refuted, and both
// views relight the box shadow alone.
TEST(Caster, FusionRemovesWhatAnotherViewSeesLit) {
  const Box box;
  const Mesh ground = Plane(20.0f);
  const Scene a(ObliqueCamera(), ground, kSun);
  const Scene b(LookAt({-5.0, 3.0, 6.0}, {0.6, 0.6, 0.0}, 480, 360, 520.0), ground, kSun);
  const auto patch = [](const Eigen::Vector3d& p) { return p.x() > 2.0 && p.x() < 2.8 && p.y() > -2.4 && p.y() < -1.6; };
  const Image va = a.VisibilityWhere(
      [&](int x, int y) { return a.OnGround(x, y) && (box.Shadows(a.Point(x, y), kSun) || patch(a.Point(x, y))); });
  const Image vb = b.BoxVisibility(box, kSun);
  size_t patch_in_b = 0;
  for (int y = 0; y < 360; ++y)
    for (int x = 0; x < 480; ++x) patch_in_b += b.OnGround(x, y) && patch(b.Point(x, y));
  ASSERT_GT(patch_in_b, 500u);  // B sees the patch, lit
  const ViewCaster ca = BuildViewCaster({a.camera, a.lighting, va, Unlabelled(a.camera), a.tracer, kSun});
  const ViewCaster cb = BuildViewCaster({b.camera, b.lighting, vb, Unlabelled(b.camera), b.tracer, kSun});
  EXPECT_EQ(ca.counts.clusters_standing, 2u);

  FusionCounts counts;
  FusionOptions threshold;  // the whole-vote rule; the default narrow vote also needs the views' v
  threshold.lit_vote = LitVote::kThreshold;
  const Mesh fused = FuseCasters({&ca, &cb}, {{a.lighting, ca.shadow_mask}, {b.lighting, cb.shadow_mask}}, a.tracer,
                                 kSun, Eigen::Vector3d::UnitZ(), threshold, &counts);
  EXPECT_EQ(counts.triangles_in, ca.mesh.triangle_count() + cb.mesh.triangle_count());
  EXPECT_GT(counts.triangles_removed, 0u);
  EXPECT_EQ(fused.triangle_count(), counts.triangles_in - counts.triangles_removed);

  const Eigen::Vector3d moved = SunFrom(235.0, 40.0);
  const NewSunVisibility a_alone(a.camera, a.lighting, a.tracer, ca.mesh, ca.shadow_mask, kSun);
  const NewSunVisibility a_fused(a.camera, a.lighting, a.tracer, fused, ca.shadow_mask, kSun);
  const NewSunVisibility b_fused(b.camera, b.lighting, b.tracer, fused, cb.shadow_mask, kSun);
  const double alone = a.BoxIoU(a_alone.Compute(moved), box, moved);
  const double together = a.BoxIoU(a_fused.Compute(moved), box, moved);
  std::printf("[ measured ] view A box-shadow IoU at +10 deg: per-view caster %.4f, fused %.4f\n", alone, together);
  EXPECT_LT(alone, 0.85);  // the moved patch counts against it
  EXPECT_GE(together, 0.9);
  EXPECT_GE(b.BoxIoU(b_fused.Compute(moved), box, moved), 0.9);
  EXPECT_GE(b.BoxIoU(b_fused.Compute(kSun), box, kSun), 0.98);
}

// Relative to the photographed visibility: the photographed sun returns it exactly, soft values
// included; a moved sun moves the shadow as the caster does.
TEST(Caster, RelativeToThePhotoReturnsItAtThePhotographedSun) {
  BoxShadowView scene(Plane(20.0f));
  const Box& box = scene.box;
  Image& visibility = scene.visibility;
  // A soft penumbra the binary caster cannot produce: 0.3 on one row of shadow pixels.
  for (int x = 0; x < 480; ++x)
    if (visibility.at(x, 200) == 0.0f) visibility.at(x, 200) = 0.3f;
  const ViewCaster caster = scene.Build();
  NewSunVisibility relight = scene.Relighter(caster);
  relight.SetPhotographedVisibility(visibility, kSun);
  const Image same = relight.Compute(kSun);
  EXPECT_EQ(same.values(), visibility.values());  // the ground faces the sun: no attached pixel
  const Eigen::Vector3d moved = SunFrom(235.0, 40.0);
  const Image v = relight.Compute(moved);
  ASSERT_TRUE(AllFiniteIn01(v));
  EXPECT_GE(scene.BoxIoU(v, box, moved), 0.9);
  EXPECT_THROW(relight.SetPhotographedVisibility(Image(10, 10, 1, 1.0f), kSun), Error);
}

TEST(Caster, GrazingSunStaysFiniteAndReproducesTheShadow) {
  const Eigen::Vector3d sun = SunFrom(225.0, 4.0);  // shadow ~14 m long
  const BoxShadowView scene(Plane(20.0f), sun);
  const Box& box = scene.box;
  const ViewCaster caster = scene.Build();
  ASSERT_TRUE(caster.mesh.vertices.allFinite());
  const NewSunVisibility relight = scene.Relighter(caster);
  const Image same = relight.Compute(sun);
  ASSERT_TRUE(AllFiniteIn01(same));
  EXPECT_GE(scene.BoxIoU(same, box, sun), 0.95);
  const Eigen::Vector3d lower = SunFrom(225.0, 1.0);
  ASSERT_TRUE(AllFiniteIn01(relight.Compute(lower)));
}

// The ground photographed under a sun 0.02° above it (n·ω = sin 0.02° ≈ 3.5e-4 < kGrazingSunCosine):
// the layers call every pixel attached shadow (v = 0); the caster built from them.
struct GrazingPlaneView {
  const Eigen::Vector3d sun = SunFrom(225.0, 0.02);
  const Scene scene{ObliqueCamera(), Plane(20.0f), sun};
  const Image visibility{scene.camera.width(), scene.camera.height(), 1, 0.0f};
  const ViewCaster caster =
      BuildViewCaster({scene.camera, scene.lighting, visibility, Unlabelled(scene.camera), scene.tracer, sun});
};

// A grazing sun is attached shadow, as the layers have it: the labels' shadow there says nothing
// about a caster, so no sheet is built.
TEST(Caster, AGrazingSunBuildsNoSheetFromAttachedShadow) {
  const GrazingPlaneView view;
  const ViewCaster& caster = view.caster;
  EXPECT_GT(caster.counts.covered_pixels, 10000u);
  EXPECT_EQ(caster.counts.attached_pixels, caster.counts.covered_pixels);
  EXPECT_EQ(caster.counts.shadow_pixels, 0u);
  EXPECT_EQ(caster.mesh.triangle_count(), 0u);
}

// Attached at the photographed sun by the layers' grazing bound (n·ω ≈ 3.5e-4, v = 0 there), then
// lit by a higher sun with nothing in its way: v' = F(ω') = 1, not v + F(ω') − F(ω) = 0, which kept
// an edge-on wall dark for every new sun. The photographed sun still returns v.
TEST(Caster, AGrazingSunAttachedAtThePhotoIsLitByANewSun) {
  const GrazingPlaneView view;
  const Eigen::Vector3d& grazing = view.sun;
  const Scene& scene = view.scene;
  const Image& visibility = view.visibility;
  const ViewCaster& caster = view.caster;
  ASSERT_EQ(caster.mesh.triangle_count(), 0u);
  NewSunVisibility relight(scene.camera, scene.lighting, scene.tracer, caster.mesh, caster.shadow_mask, grazing);
  relight.SetPhotographedVisibility(visibility, grazing);
  EXPECT_EQ(relight.Compute(grazing).values(), visibility.values());
  const Image v = relight.Compute(kSun);
  size_t covered = 0, lit = 0;
  for (size_t p = 0; p < v.pixel_count(); ++p)
    if (scene.lighting.covered.values()[p]) {
      ++covered;
      lit += v.values()[p] == 1.0f;
    }
  EXPECT_GT(covered, 10000u);
  EXPECT_EQ(lit, covered);
}

TEST(Caster, AllShadowViewStaysInShadow) {
  const Scene scene(ObliqueCamera(), Plane(20.0f), kSun);
  const Image visibility(scene.camera.width(), scene.camera.height(), 1, 0.0f);
  const ViewCaster caster =
      BuildViewCaster({scene.camera, scene.lighting, visibility, Unlabelled(scene.camera), scene.tracer, kSun});
  EXPECT_EQ(caster.counts.shadow_pixels, caster.counts.covered_pixels);
  EXPECT_EQ(caster.counts.lit_rays, 0u);
  ASSERT_TRUE(caster.mesh.vertices.allFinite());
  NewSunVisibility relight(scene.camera, scene.lighting, scene.tracer, caster.mesh, caster.shadow_mask, kSun);
  const Image v = relight.Compute(kSun);
  ASSERT_TRUE(AllFiniteIn01(v));
  size_t dark = 0, covered = 0;
  for (size_t p = 0; p < v.pixel_count(); ++p)
    if (scene.lighting.covered.values()[p]) {
      ++covered;
      dark += v.values()[p] < 0.5f;
    }
  // The whole image is one unsupported cluster: the standing prior's distances for it have steps
  // that the caster-distance rule cuts (98.1 % dark measured, 99 % without the rule).
  EXPECT_GE(dark, covered * 97 / 100);
  // Relative to the photo (as relight runs), the photographed sun returns it: all in shadow.
  relight.SetPhotographedVisibility(visibility, kSun);
  EXPECT_EQ(relight.Compute(kSun).values(), visibility.values());
}

// A shadow-free view builds an empty caster. The box is in the proxy: where its original shadow
// fell in view, the view's lit pixels contradict it, and the new sun does not bring the proxy's
// shadow back; a view that never saw its shadow keeps the proxy's shadow for the new sun.
TEST(Caster, ShadowFreeViewKeepsOnlyTheProxyShadowsItDoesNotContradict) {
  const Box box;
  const Mesh proxy = box.AddTo(Plane(20.0f));
  {
    BoxShadowView scene(proxy);
    scene.visibility = Image(scene.camera.width(), scene.camera.height(), 1, 1.0f);  // lit everywhere
    const ViewCaster caster = scene.Build();
    EXPECT_EQ(caster.counts.shadow_pixels, 0u);
    EXPECT_EQ(caster.mesh.triangle_count(), 0u);
    const NewSunVisibility relight = scene.Relighter(caster);
    EXPECT_GE(relight.proxy_triangles_without_data(), 2u);  // at least the ground's own
    EXPECT_LE(relight.proxy_triangles_without_data(), 2u + 12u - 4u);  // lit rays crossed the box
    const Eigen::Vector3d moved = SunFrom(235.0, 40.0);
    const Image v = relight.Compute(moved);
    ASSERT_TRUE(AllFiniteIn01(v));
    EXPECT_LT(scene.BoxIoU(v, box, moved), 0.1);
  }
  {
    // Looking at the ground on the box's -x side: neither the box nor its original shadow
    // (+x +y) is in view.
    const Camera side = LookAt({-4.0, -5.0, 4.0}, {-4.0, 0.0, 0.0}, 320, 240, 400.0);
    const Scene scene(side, proxy, kSun);
    const Image lit(side.width(), side.height(), 1, 1.0f);
    const ViewCaster caster = BuildViewCaster({side, scene.lighting, lit, Unlabelled(side), scene.tracer, kSun});
    const NewSunVisibility relight(side, scene.lighting, scene.tracer, caster.mesh, caster.shadow_mask, kSun);
    EXPECT_EQ(relight.proxy_triangles_without_data(), 14u);
    const Eigen::Vector3d from_east = SunFrom(0.0, 20.0);  // the shadow now falls to -x, into view
    const Image v = relight.Compute(from_east);
    size_t truth = 0;
    for (int y = 0; y < side.height(); ++y)
      for (int x = 0; x < side.width(); ++x) truth += scene.OnGround(x, y) && box.Shadows(scene.Point(x, y), from_east);
    ASSERT_GT(truth, 500u);
    EXPECT_GE(scene.BoxIoU(v, box, from_east), 0.9);
  }
}

// The proxy blend (BlendWithProxy): the view sees the ground lit everywhere, so its lit rays
// refute the box and the caster casts nothing; the blended proxy (with the box) casts the analytic
// box shadow with weight 1 − α, α = 1 − Δφ / 60°.
TEST(NewSunVisibility, ProxyBlendWeighsTheProxyShadowByTheAzimuthTurned) {
  const Mesh proxy = Box().AddTo(Plane(20.0f));
  BoxShadowView scene(proxy);
  const Box& box = scene.box;
  scene.visibility = Image(scene.camera.width(), scene.camera.height(), 1, 1.0f);  // lit everywhere
  const ViewCaster caster = scene.Build();
  const NewSunVisibility plain = scene.Relighter(caster);
  NewSunVisibility blended = scene.Relighter(caster);
  blended.BlendWithProxy(std::make_shared<const RayTracer>(proxy));
  // At the photographed sun and for a move in elevation alone, nothing changes (α = 1).
  for (const Eigen::Vector3d& sun : {kSun, SunFrom(225.0, 55.0)}) {
    NewSunStats stats;
    EXPECT_EQ(blended.Compute(sun, &stats).values(), plain.Compute(sun).values());
    EXPECT_NEAR(stats.caster_weight, 1.0, 1e-12);
    EXPECT_EQ(stats.proxy_rays, 0u);
  }
  // Turned 30°: α = 1/2. The caster's v' is lit on the ground, so v' is 1/2 in the proxy's
  // (analytic) box shadow and 1 elsewhere.
  const Eigen::Vector3d turned = SunFrom(255.0, 40.0);
  NewSunStats stats;
  const Image v = blended.Compute(turned, &stats);
  ASSERT_TRUE(AllFiniteIn01(v));
  EXPECT_NEAR(stats.caster_weight, 0.5, 1e-12);
  EXPECT_GT(stats.proxy_rays, 0u);
  const Image own = plain.Compute(turned);
  size_t ground = 0, caster_lit = 0, half_in_shadow = 0, shadow = 0, one_in_light = 0, light = 0;
  for (int y = 0; y < scene.camera.height(); ++y)
    for (int x = 0; x < scene.camera.width(); ++x) {
      if (!scene.OnGround(x, y)) continue;
      ++ground;
      caster_lit += own.at(x, y) == 1.0f;
      if (box.Shadows(scene.Point(x, y), turned)) {
        ++shadow;
        half_in_shadow += v.at(x, y) == 0.5f;
      } else {
        ++light;
        one_in_light += v.at(x, y) == 1.0f;
      }
    }
  EXPECT_EQ(caster_lit, ground);  // the caster's own v': lit on the whole ground
  ASSERT_GT(shadow, 1000u);
  EXPECT_GE(static_cast<double>(half_in_shadow) / shadow, 0.98);
  EXPECT_GE(static_cast<double>(one_in_light) / light, 0.995);
  // Turned 90°: α = 0, v' is the proxy's shadow.
  const Eigen::Vector3d across = SunFrom(315.0, 40.0);
  EXPECT_GE(scene.BoxIoU(blended.Compute(across), box, across), 0.98);
  EXPECT_LT(scene.BoxIoU(plain.Compute(across), box, across), 0.1);
}

// At α = 0 the caster's v' counts for nothing: its rays are not traced, and v' is, to the bit, the
// proxy's own unfiltered cast shadow (a proxy-only NewSunVisibility without morphology or blur),
// relative to the photographed v as relight runs it.
TEST(NewSunVisibility, ZeroCasterWeightTracesTheProxyAlone) {
  const Mesh proxy = Box().AddTo(Plane(20.0f));
  const BoxShadowView scene(proxy);
  const ViewCaster caster = scene.Build();
  NewSunVisibility blended = scene.Relighter(caster);
  blended.SetPhotographedVisibility(scene.visibility, kSun);
  blended.BlendWithProxy(std::make_shared<const RayTracer>(proxy));
  NewSunOptions plain_options;
  plain_options.proxy_shadow = ProxyShadow::kAll;
  plain_options.morphology_radius = 0;
  plain_options.blur_sigma_px = 0.0;
  const NewSunVisibility proxy_only(scene.camera, scene.lighting, scene.tracer, Mesh(), caster.shadow_mask, kSun,
                                    Eigen::Vector3d::UnitZ(), plain_options);
  for (const double turn : {61.0, 90.0, 180.0}) {
    const Eigen::Vector3d sun = SunFrom(225.0 + turn, 40.0);
    NewSunStats stats;
    const Image v = blended.Compute(sun, &stats);
    EXPECT_EQ(stats.caster_weight, 0.0) << turn;
    EXPECT_EQ(stats.rays, 0u) << turn;
    EXPECT_EQ(stats.cast_pixels, 0u) << turn;
    EXPECT_GT(stats.proxy_rays, 0u) << turn;
    EXPECT_EQ(v.values(), proxy_only.Compute(sun).values()) << turn;
  }
  NewSunStats stats;  // a turn under 60°: both traced
  blended.Compute(SunFrom(225.0 + 30.0, 40.0), &stats);
  EXPECT_GT(stats.rays, 0u);
  EXPECT_GT(stats.proxy_rays, 0u);
}

TEST(Caster, NoProxyHitsAndNoSupportGiveFiniteEmptyOutputs) {
  // Small specks (< 100 px) go to light whatever the policy.
  const Scene scene(ObliqueCamera(), Plane(20.0f), kSun);
  const Image specks = scene.VisibilityWhere([](int x, int y) { return x % 40 < 5 && y % 40 < 5; });
  const ViewCaster caster =
      BuildViewCaster({scene.camera, scene.lighting, specks, Unlabelled(scene.camera), scene.tracer, kSun});
  EXPECT_GT(caster.counts.clusters, 10u);
  EXPECT_EQ(caster.counts.clusters_removed_small, caster.counts.clusters);
  EXPECT_EQ(caster.counts.pixels_moved_to_light, caster.counts.shadow_pixels);
  EXPECT_EQ(caster.mesh.triangle_count(), 0u);
  size_t left = 0;
  for (const uint8_t m : caster.shadow_mask.values()) left += m;
  EXPECT_EQ(left, 0u);
}

TEST(Caster, LabelledShadowCountsAsShadow) {
  const Scene scene(ObliqueCamera(), Plane(20.0f), kSun);
  const Image lit(scene.camera.width(), scene.camera.height(), 1, 1.0f);
  Image labels = Unlabelled(scene.camera);
  for (int y = 100; y < 200; ++y)
    for (int x = 100; x < 200; ++x) labels.at(x, y) = 0.0f;
  const ViewCaster caster = BuildViewCaster({scene.camera, scene.lighting, lit, labels, scene.tracer, kSun});
  EXPECT_EQ(caster.counts.shadow_pixels, 100u * 100u);
}

TEST(Caster, BadInputsThrowErrors) {
  const Scene scene(ObliqueCamera(), Plane(20.0f), kSun);
  const Image lit(scene.camera.width(), scene.camera.height(), 1, 1.0f);
  const Image labels = Unlabelled(scene.camera);
  const Image small(10, 10, 1, 1.0f);
  EXPECT_THROW(BuildViewCaster({scene.camera, scene.lighting, small, labels, scene.tracer, kSun}), Error);
  EXPECT_THROW(BuildViewCaster({scene.camera, scene.lighting, lit, labels, scene.tracer, SunFrom(0, -5)}), Error);
  EXPECT_THROW(BuildViewCaster({scene.camera, scene.lighting, lit, labels, scene.tracer, Eigen::Vector3d::Zero()}), Error);
  const NewSunVisibility relight(scene.camera, scene.lighting, scene.tracer, Mesh(), Mask(480, 360, 1, 0), kSun);
  EXPECT_THROW(relight.Compute(SunFrom(10.0, -1.0)), Error);
  EXPECT_THROW(relight.Compute(Eigen::Vector3d(NAN, 0.0, 1.0)), Error);
  const Image v = relight.Compute(Eigen::Vector3d(0.0, 0.0, 2.0));  // not unit: normalised
  EXPECT_TRUE(AllFiniteIn01(v));
}

// Issue 6, the shadow source per caster triangle: with the box in the proxy, the proxy's own
// shadow at the photographed sun is the photographed one, so the proxy (a full 3-D box) casts it
// for the new sun and the sheet goes; with the box missing from the proxy the sheet stays whole.
TEST(Caster, ProxyThatHasTheBoxCastsItsShadowInsteadOfTheSheet) {
  const BoxShadowView scene(Box().AddTo(Plane(20.0f)));
  const Box& box = scene.box;
  const ViewCaster caster = scene.Build();
  SheetSelectionCounts counts;
  const ViewCaster selected = CasterWhereProxyDisagrees(
      caster, ProxyLitCrossings(scene.lighting, caster.shadow_mask, scene.tracer, kSun), 3, &counts);
  EXPECT_EQ(counts.triangles_in, caster.mesh.triangle_count());
  EXPECT_GE(counts.triangles_on_proxy, caster.mesh.triangle_count() * 9 / 10);
  EXPECT_EQ(selected.mesh.triangle_count(), counts.triangles_in - counts.triangles_on_proxy);
  EXPECT_EQ(selected.triangle_pixel.size(), selected.mesh.triangle_count());
  EXPECT_EQ(selected.shadow_mask.values(), caster.shadow_mask.values());
  const NewSunVisibility sheet = scene.Relighter(caster);
  const NewSunVisibility proxy = scene.Relighter(selected);
  EXPECT_GE(scene.BoxIoU(proxy.Compute(kSun), box, kSun), 0.98);
  for (const double daz : {10.0, 40.0}) {
    const Eigen::Vector3d moved = SunFrom(225.0 + daz, 40.0);
    const double with_sheet = scene.BoxIoU(sheet.Compute(moved), box, moved);
    const double from_proxy = scene.BoxIoU(proxy.Compute(moved), box, moved);
    std::printf("[ measured ] box in proxy, azimuth %+.0f: sheet + proxy IoU %.4f, proxy where it agrees %.4f\n", daz,
                with_sheet, from_proxy);
    EXPECT_GE(from_proxy, 0.94) << daz;
    EXPECT_GE(from_proxy, with_sheet - 0.005) << daz;
    if (daz > 20.0) {
      EXPECT_GT(from_proxy, with_sheet + 0.01);  // the sheet extrapolates a large move
    }
  }
}

TEST(Caster, ProxyMissingTheBoxKeepsTheWholeSheet) {
  const BoxShadowView scene(Plane(20.0f));
  const Box& box = scene.box;
  const ViewCaster caster = scene.Build();
  SheetSelectionCounts counts;
  const ViewCaster selected = CasterWhereProxyDisagrees(
      caster, ProxyLitCrossings(scene.lighting, caster.shadow_mask, scene.tracer, kSun), 3, &counts);
  EXPECT_GT(counts.triangles_in, 3000u);
  EXPECT_EQ(counts.triangles_on_proxy, 0u);
  EXPECT_TRUE(selected.mesh.vertices == caster.mesh.vertices);
  EXPECT_TRUE(selected.mesh.triangles == caster.mesh.triangles);
  const NewSunVisibility relight = scene.Relighter(selected);
  const Eigen::Vector3d moved = SunFrom(235.0, 40.0);
  EXPECT_GE(scene.BoxIoU(relight.Compute(moved), box, moved), 0.9);
}

// A proxy box fatter than the true one casts a shadow the photograph refutes: the lit pixels inside
// its shadow cross its sun-facing triangles, so they do not count as agreeing and the sheet stays.
TEST(Caster, ProxyShadowThePhotoRefutesKeepsTheSheet) {
  Box fat;
  fat.lo = {-0.8, -0.8, 0.0};
  fat.hi = {0.8, 0.8, 1.3};
  const BoxShadowView scene(fat.AddTo(Plane(20.0f)));  // the photographed shadow is the true box's
  const Box& box = scene.box;
  const ViewCaster caster = scene.Build();
  EXPECT_GT(caster.counts.proxy_hits, caster.counts.shadow_pixels * 9 / 10);  // every shadow ray hits the fat box
  SheetSelectionCounts counts;
  const ViewCaster selected = CasterWhereProxyDisagrees(
      caster, ProxyLitCrossings(scene.lighting, caster.shadow_mask, scene.tracer, kSun), 3, &counts);
  EXPECT_LT(counts.triangles_on_proxy, counts.triangles_in / 10);
  const NewSunVisibility relight = scene.Relighter(selected);
  EXPECT_GE(scene.BoxIoU(relight.Compute(kSun), box, kSun), 0.97);
}

// Two floating squares at 0.5 m and 2 m whose ground shadows touch: adjacent shadow pixels have
// caster distances 0.78 m and 3.1 m. A triangle joining them is a curtain along the sun rays that
// a moved sun sees broadside; the caster-distance rule leaves it out.
TEST(Caster, CasterDistanceJumpLeavesNoCurtainBetweenOccluders) {
  const auto square = [](const Mesh& base, double x0, double y0, double size, double height) {
    Mesh mesh = base;
    const Eigen::Index v0 = mesh.vertices.rows(), t0 = mesh.triangles.rows();
    mesh.vertices.conservativeResize(v0 + 4, 3);
    const float x1 = static_cast<float>(x0 + size), y1 = static_cast<float>(y0 + size), z = static_cast<float>(height);
    mesh.vertices.row(v0 + 0) << static_cast<float>(x0), static_cast<float>(y0), z;
    mesh.vertices.row(v0 + 1) << x1, static_cast<float>(y0), z;
    mesh.vertices.row(v0 + 2) << x1, y1, z;
    mesh.vertices.row(v0 + 3) << static_cast<float>(x0), y1, z;
    mesh.triangles.conservativeResize(t0 + 2, 3);
    mesh.triangles.row(t0) << v0, v0 + 1, v0 + 2;
    mesh.triangles.row(t0 + 1) << v0, v0 + 2, v0 + 3;
    return mesh;
  };
  // kSun moves a shadow by 0.8427 h in +x and +y: the 2 m square's shadow starts where the 0.5 m
  // square's ends (y = 1.42), overlapping it by 2 cm so that the two are one cluster.
  struct Square { double x0, y0, size, height; };
  const std::vector<Square> squares = {{0.0, 0.0, 1.0, 0.5}, {-1.265, -0.285, 1.0, 2.0}};
  Mesh proxy = Plane(20.0f);
  for (const Square& q : squares) proxy = square(proxy, q.x0, q.y0, q.size, q.height);
  const Scene scene(ObliqueCamera(), proxy, kSun);
  const auto shadowed = [&](const Eigen::Vector3d& p, const Eigen::Vector3d& sun) {
    for (const Square& q : squares) {
      const Eigen::Vector3d hit = p + (q.height / sun.z()) * sun;
      if (hit.x() > q.x0 && hit.x() < q.x0 + q.size && hit.y() > q.y0 && hit.y() < q.y0 + q.size) return true;
    }
    return false;
  };
  const auto iou = [&](const Image& v, const Eigen::Vector3d& sun) {
    size_t both = 0, either = 0;
    for (int y = 0; y < scene.camera.height(); ++y)
      for (int x = 0; x < scene.camera.width(); ++x) {
        if (!scene.OnGround(x, y)) continue;
        const bool truth = shadowed(scene.Point(x, y), sun), ours = v.at(x, y) < 0.5f;
        both += truth && ours;
        either += truth || ours;
      }
    return either ? static_cast<double>(both) / either : 1.0;
  };
  const Image visibility = scene.VisibilityWhere([&](int x, int y) { return scene.OnGround(x, y) && shadowed(scene.Point(x, y), kSun); });
  const CasterInput input{scene.camera, scene.lighting, visibility, Unlabelled(scene.camera), scene.tracer, kSun};
  CasterOptions off;
  off.max_caster_distance_jump = 1e9;
  const ViewCaster split = BuildViewCaster(input), joined = BuildViewCaster(input, off);
  EXPECT_EQ(split.counts.clusters, 1u);
  EXPECT_GT(split.counts.blocks_split_caster_jump, 10u);
  EXPECT_EQ(joined.counts.blocks_split_caster_jump, 0u);
  EXPECT_LT(split.mesh.triangle_count(), joined.mesh.triangle_count());
  // The sheet alone (no proxy shadow): both recast the photographed shadow; moved, the curtain shows.
  NewSunOptions sheet_only;
  sheet_only.proxy_shadow = ProxyShadow::kNone;
  const NewSunVisibility a(scene.camera, scene.lighting, scene.tracer, split.mesh, split.shadow_mask, kSun, Eigen::Vector3d::UnitZ(), sheet_only);
  const NewSunVisibility b(scene.camera, scene.lighting, scene.tracer, joined.mesh, joined.shadow_mask, kSun, Eigen::Vector3d::UnitZ(), sheet_only);
  EXPECT_GE(iou(a.Compute(kSun), kSun), 0.97);
  EXPECT_GE(iou(b.Compute(kSun), kSun), 0.97);
  const Eigen::Vector3d moved = SunFrom(255.0, 40.0);
  const double with_rule = iou(a.Compute(moved), moved), without = iou(b.Compute(moved), moved);
  std::printf("[ measured ] azimuth +30: IoU %.4f with the caster-distance rule, %.4f without\n", with_rule, without);
  // Not 1: the camera does not see the ground under the low square, so the sheet lacks that part.
  EXPECT_GE(with_rule, 0.8);
  EXPECT_GT(with_rule, without + 0.05);
}

TEST(Caster, SameInputSameBytes) {
  const BoxShadowView scene(Plane(20.0f));
  const ViewCaster a = scene.Build();
  const ViewCaster b = scene.Build();
  ASSERT_EQ(a.mesh.vertices.rows(), b.mesh.vertices.rows());
  EXPECT_TRUE(a.mesh.vertices == b.mesh.vertices);
  EXPECT_TRUE(a.mesh.triangles == b.mesh.triangles);
  const NewSunVisibility relight = scene.Relighter(a);
  EXPECT_EQ(relight.Compute(SunFrom(230.0, 35.0)).values(), relight.Compute(SunFrom(230.0, 35.0)).values());
}

// Coarse-to-fine tracing (NewSunOptions::trace_stride 2) against a ray from every pixel: the box
// both missing from the proxy (caster shadow) and in it (proxy shadow), suns around the photo's,
// with under half the rays.
TEST(NewSunVisibility, CoarseToFineTracingMatchesEveryPixel) {
  for (const bool box_in_proxy : {false, true}) {
    const BoxShadowView scene(box_in_proxy ? Box().AddTo(Plane(20.0f)) : Plane(20.0f));
    const ViewCaster caster = scene.Build();
    NewSunOptions every_pixel, coarse;
    every_pixel.trace_stride = 1;
    coarse.trace_stride = 2;
    const NewSunVisibility reference = scene.Relighter(caster, every_pixel);
    const NewSunVisibility fast = scene.Relighter(caster, coarse);
    for (const Eigen::Vector3d& sun : {kSun, SunFrom(235.0, 40.0), SunFrom(200.0, 30.0), SunFrom(260.0, 55.0)}) {
      NewSunStats reference_stats, fast_stats;
      const Image a = reference.Compute(sun, &reference_stats), b = fast.Compute(sun, &fast_stats);
      size_t differ = 0, flips = 0;
      for (size_t p = 0; p < a.pixel_count(); ++p) {
        differ += a.values()[p] != b.values()[p];
        flips += (a.values()[p] < 0.5f) != (b.values()[p] < 0.5f);
      }
      // Exact with the proxy's box; with the caster sheet a few pixels at its ragged rim (measured:
      // at most 30 values, 3 shadow flips of 172800) — the stated tolerance is 10x that.
      EXPECT_LE(differ, a.pixel_count() / 500) << "box in proxy " << box_in_proxy;
      EXPECT_LE(flips, a.pixel_count() / 5000) << "box in proxy " << box_in_proxy;
      if (box_in_proxy) {
        EXPECT_EQ(a.values(), b.values());
      }
      EXPECT_EQ(reference_stats.rays, reference_stats.domain_pixels);
      EXPECT_EQ(fast_stats.domain_pixels, reference_stats.domain_pixels);
      EXPECT_LT(fast_stats.rays, reference_stats.rays / 2);  // the point of it
    }
  }
}

// The fused blur against a brute-force 2-D normalised Gaussian over the domain (covered, facing ω').
TEST(NewSunVisibility, BlurIsTheNormalisedGaussianOverTheDomain) {
  const BoxShadowView scene(Box().AddTo(Plane(20.0f)));
  const ViewCaster caster = scene.Build();
  NewSunOptions sharp, blurred;
  sharp.blur_sigma_px = 0.0;
  blurred.blur_sigma_px = 1.3;
  const NewSunVisibility a = scene.Relighter(caster, sharp);
  const NewSunVisibility b = scene.Relighter(caster, blurred);
  const Eigen::Vector3d sun = SunFrom(240.0, 35.0);
  const Image v = a.Compute(sun), blur = b.Compute(sun);
  const int w = scene.camera.width(), h = scene.camera.height(), radius = 3;  // ceil(2 σ)
  auto in_domain = [&](int x, int y) {
    return scene.lighting.covered.at(x, y) &&
           Eigen::Map<const Eigen::Vector3f>(scene.lighting.normal_world.pixel(x, y)).cast<double>().dot(sun) > 0.0;
  };
  double worst = 0.0;
  size_t blurred_pixels = 0;
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      if (!in_domain(x, y)) {
        EXPECT_EQ(blur.at(x, y), v.at(x, y));  // attached 0, uncovered 1
        continue;
      }
      double num = 0.0, den = 0.0;
      for (int dy = -radius; dy <= radius; ++dy)
        for (int dx = -radius; dx <= radius; ++dx) {
          const int u = x + dx, t = y + dy;
          if (u < 0 || t < 0 || u >= w || t >= h || !in_domain(u, t)) continue;
          const double k = std::exp(-0.5 * (dx * dx + dy * dy) / (1.3 * 1.3));
          num += k * v.at(u, t);
          den += k;
        }
      const double expected = num / den;
      worst = std::max(worst, std::abs(expected - blur.at(x, y)));
      blurred_pixels += expected > 0.01 && expected < 0.99;
    }
  EXPECT_LT(worst, 1e-5);
  EXPECT_GT(blurred_pixels, 100u);  // there are shadow edges to blur
}

TEST(CasterWeight, FallsWithTheAzimuthChangeOnly) {
  const Eigen::Vector3d up = Eigen::Vector3d::UnitZ(), sun = SunFrom(135, 40);
  EXPECT_EQ(CasterWeight(sun, sun, up), 1.0);
  EXPECT_NEAR(CasterWeight(sun, SunFrom(135, 25), up), 1.0, 1e-12);  // elevation moves keep the caster
  EXPECT_NEAR(CasterWeight(sun, SunFrom(135, 70), up), 1.0, 1e-12);
  EXPECT_NEAR(CasterWeight(sun, SunFrom(145, 40), up), 1.0 - 10.0 / 60.0, 1e-12);
  EXPECT_NEAR(CasterWeight(sun, SunFrom(105, 30), up), 0.5, 1e-12);  // either way round
  EXPECT_NEAR(CasterWeight(sun, SunFrom(175, 40), up, 80.0), 0.5, 1e-12);
  EXPECT_EQ(CasterWeight(sun, SunFrom(215, 40), up), 0.0);          // beyond 60°: the proxy's alone
  EXPECT_EQ(CasterWeight(sun, SunFrom(-45, 40), up), 0.0);           // 180°
  EXPECT_NEAR(CasterWeight(sun, 3.0 * SunFrom(165, 40), 2.0 * up), 0.5, 1e-12);  // scale-free
  EXPECT_EQ(CasterWeight(sun, up, up), 1.0);                          // a zenith sun has no azimuth
  EXPECT_EQ(CasterWeight(sun, SunFrom(215, 40), up, 0.0), 1.0);       // disabled
  EXPECT_THROW(CasterWeight(sun, sun, Eigen::Vector3d::Zero()), Error);
}

}  // namespace
}  // namespace sunshift
