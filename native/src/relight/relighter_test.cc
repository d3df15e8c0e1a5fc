#include "relight/relighter.h"

#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <vector>

#include "testing/sun.h"

namespace sunshift {
namespace {

using testing::kPi;
using testing::Sun;

// Three covered pixels, no sky: 0 an ordinary sun-facing pixel, 1 a labelled-lit pixel whose proxy
// normal faces away from the sun but whose layers measured S_sun = L_sun · 0.5 (stage 6's
// facing-away estimate), 2 a true attached shadow (S_sun = 0, v = 0). The visibility function is
// the proxy's convention: 0 where the proxy normal faces away from ω', else 1.
struct MeasuredScene {
  Eigen::Vector3d omega = Sun(40, 135), color{1.4, 1.35, 1.25};
  std::array<Eigen::Vector3d, 3> normals = ProxyNormals(omega);
  ViewRelighter relighter{Inputs(omega, color, normals), Model(omega, color), ProxyConvention(normals)};

  static std::array<Eigen::Vector3d, 3> ProxyNormals(const Eigen::Vector3d& omega) {
    const Eigen::Vector3d across = omega.unitOrthogonal();
    return {(0.8 * omega + 0.6 * across).normalized(),
            (std::cos(100 * kPi / 180) * omega + std::sin(100 * kPi / 180) * across).normalized(),
            (-0.3 * omega + std::sqrt(1 - 0.09) * across).normalized()};
  }

  static RelightViewInputs Inputs(const Eigen::Vector3d& omega, const Eigen::Vector3d& color,
                                  const std::array<Eigen::Vector3d, 3>& n) {
    const int w = 3, h = 1;
    RelightViewInputs in{"synthetic", Camera(CameraModel::kPinhole, w, h, {2.0, 2.0, 1.5, 0.5}), Image(w, h, 3),
                         IntrinsicLayers(), Mask(w, h, 1, 1), Image(w, h, 3)};
    IntrinsicLayers& l = in.layers;
    l.sun_shading = Image(w, h, 3, 0.0f);
    l.sky_shading = Image(w, h, 3, 0.05f);
    l.indirect_shading = Image(w, h, 3, 0.02f);
    l.visibility = Image(w, h, 1, 1.0f);
    l.visibility.at(2, 0) = 0.0f;
    l.shadow_label = Image(w, h, 1, 0.5f);
    l.reflectance = Image(w, h, 3);
    const double measured[3] = {std::max(0.0, n[0].dot(omega)), 0.5, 0.0};
    for (int x = 0; x < w; ++x)
      for (int c = 0; c < 3; ++c) {
        in.normal_world.at(x, 0, c) = static_cast<float>(n[x][c]);
        l.sun_shading.at(x, 0, c) = static_cast<float>(color[c] * measured[x]);
        in.photo.at(x, 0, c) = 0.02f + 0.005f * x + 0.002f * c;
        const float total = l.visibility.at(x, 0) * l.sun_shading.at(x, 0, c) + l.sky_shading.at(x, 0, c) +
                            l.indirect_shading.at(x, 0, c);
        l.reflectance.at(x, 0, c) = in.photo.at(x, 0, c) / total;  // < 1 here: no clamp
      }
    return in;
  }
  static LightingModel Model(const Eigen::Vector3d& omega, const Eigen::Vector3d& color) {
    LightingModel m;
    m.sun_direction = omega;
    m.sun_color = color;
    return m;  // no fitted sky: w_sky = w_ind = 1; SunRadiance::kFixed: w_sun = 1
  }
  static VisibilityFunction ProxyConvention(const std::array<Eigen::Vector3d, 3>& normals) {
    return [normals](const Eigen::Vector3d& sun, Image* v, NewSunStats*) {
      v->Resize(3, 1, 1, 1.0f);
      for (int x = 0; x < 3; ++x) v->at(x, 0) = normals[static_cast<size_t>(x)].dot(sun) > 0.0 ? 1.0f : 0.0f;
    };
  }
};

TEST(ViewRelighter, PhotographedSunReturnsThePhotoWithAMeasuredCosine) {
  const MeasuredScene s;
  EXPECT_EQ(s.relighter.measured_cosine_pixels(), 1u);
  const RelightResult same = s.relighter.Relight(s.omega, SunRadiance::kFixed);
  // Pixel 1: the proxy says attached (v' = 0), the layers say lit with S_sun > 0: the layers win.
  EXPECT_EQ(same.visibility.at(1, 0), 1.0f);
  EXPECT_EQ(same.visibility.at(2, 0), 0.0f);
  for (int x = 0; x < 3; ++x)
    for (int c = 0; c < 3; ++c) {
      const float photo = s.relighter.inputs().photo.at(x, 0, c);
      EXPECT_NEAR(same.radiance.at(x, 0, c), photo, 1e-6f * photo) << x;
    }
}

TEST(ViewRelighter, MeasuredCosineMovesWithTheSun) {
  const MeasuredScene s;
  const Image& n_e = s.relighter.inputs().normal_world;
  const Eigen::Vector3d effective = Eigen::Map<const Eigen::Vector3f>(n_e.pixel(1, 0)).cast<double>();
  EXPECT_NEAR(effective.dot(s.omega), 0.5, 1e-6);
  const IntrinsicLayers& l = s.relighter.inputs().layers;
  for (const Eigen::Vector3d& sun : {Sun(40, 145), Sun(55, 135), Sun(20, 100), Sun(30, 315)}) {
    const RelightResult relit = s.relighter.Relight(sun, SunRadiance::kFixed);
    const double cosine = effective.dot(sun);
    const bool proxy_attached = s.normals[1].dot(sun) <= 0.0;
    // v' there: the layers' v (1) while the measured surface faces the sun, 0 once it turns away.
    if (proxy_attached) {
      EXPECT_EQ(relit.visibility.at(1, 0), cosine > 0.0 ? 1.0f : 0.0f);
    }
    EXPECT_EQ(s.relighter.Visibility(sun).at(1, 0), relit.visibility.at(1, 0));  // the compositor's v'
    for (int c = 0; c < 3; ++c) {
      const double expected = l.reflectance.at(1, 0, c) * (l.sky_shading.at(1, 0, c) + l.indirect_shading.at(1, 0, c) +
                                                            relit.visibility.at(1, 0) * s.color[c] * std::max(0.0, cosine));
      EXPECT_NEAR(relit.radiance.at(1, 0, c), expected, 1e-5);
      // The ordinary pixel keeps the proxy's cosine.
      const double ordinary = l.reflectance.at(0, 0, c) *
          (l.sky_shading.at(0, 0, c) + l.indirect_shading.at(0, 0, c) +
           relit.visibility.at(0, 0) * s.color[c] * std::max(0.0, s.normals[0].dot(sun)));
      EXPECT_NEAR(relit.radiance.at(0, 0, c), ordinary, 1e-5);
    }
    for (const float x : relit.radiance.values()) EXPECT_TRUE(std::isfinite(x) && x >= 0.0f);
  }
}

// A measured pixel whose proxy normal grazes the sun (0 < n·ω <= kGrazingSunCosine): the visibility
// function calls it attached (NewSunVisibility's bound, the layers'), so the layers' v must stand in
// for v' there as for a proxy normal facing away, or the photographed sun loses its measured S_sun.
TEST(ViewRelighter, AGrazingProxyNormalKeepsTheLayersVisibility) {
  const Eigen::Vector3d omega = Sun(40, 135), color{1.4, 1.35, 1.25};
  std::array<Eigen::Vector3d, 3> normals = MeasuredScene::ProxyNormals(omega);
  const Eigen::Vector3d across = omega.unitOrthogonal();
  normals[1] = (5e-4 * omega + std::sqrt(1.0 - 25e-8) * across).normalized();
  const VisibilityFunction grazing_bound = [normals](const Eigen::Vector3d& sun, Image* v, NewSunStats*) {
    v->Resize(3, 1, 1, 1.0f);
    for (int x = 0; x < 3; ++x)
      v->at(x, 0) = normals[static_cast<size_t>(x)].dot(sun) > kGrazingSunCosine ? 1.0f : 0.0f;
  };
  const ViewRelighter relighter(MeasuredScene::Inputs(omega, color, normals), MeasuredScene::Model(omega, color),
                                grazing_bound);
  ASSERT_EQ(relighter.measured_cosine_pixels(), 1u);
  const RelightResult same = relighter.Relight(omega, SunRadiance::kFixed);
  EXPECT_EQ(same.visibility.at(1, 0), 1.0f);
  for (int c = 0; c < 3; ++c) {
    const float photo = relighter.inputs().photo.at(1, 0, c);
    EXPECT_NEAR(same.radiance.at(1, 0, c), photo, 1e-6f * photo);
  }
}

}  // namespace
}  // namespace sunshift
