// One view, relit for any new sun (stage 9). Everything that does not depend on the sun — the
// layers, the pixels' points and normals, the sky pixels and their directions, the shadow
// geometry — is prepared once, so a new sun costs one shadow query and one pass over the pixels:
// the Blender add-on calls this on every turn of the Sun lamp.
#pragma once

#include <Eigen/Core>
#include <functional>
#include <string>
#include <vector>

#include "core/image.h"
#include "geometry/camera.h"
#include "intrinsic/layers.h"
#include "relight/caster.h"
#include "relight/relight.h"

namespace sunshift {

// v' per pixel (1 channel, [0,1], 1 where the proxy does not cover) for a unit sun direction, into
// `visibility`; `stats` (may be null) receives the phases' timings and counts.
using VisibilityFunction = std::function<void(const Eigen::Vector3d& sun, Image* visibility, NewSunStats* stats)>;

struct RelightViewInputs {
  std::string name;
  Camera camera;
  Image photo;              // linear RGB: uncovered pixels are taken from it
  IntrinsicLayers layers;   // out/layers/<name>.exr
  Mask covered;             // 1 where the proxy is seen
  Image normal_world;       // 3 ch, unit: the proxy's normals the layers were decomposed with (ViewRelighter
                            // keeps the effective normals of MeasuredSunNormals in its copy)
};

// Wall and process-CPU milliseconds of one Relight() (reported by the bench, never asserted).
struct RelightTimings {
  NewSunStats visibility;  // v': rays, morphology, blur (and the change to the photo's v)
  double visibility_ms = 0, visibility_cpu_ms = 0;
  double recombine_ms = 0, recombine_cpu_ms = 0;
  double sky_ms = 0, sky_cpu_ms = 0;      // weights and the sky recolouring
  double total_ms = 0, total_cpu_ms = 0;
};

struct RelightResult {
  Image radiance;           // 3 ch linear
  Image visibility;         // v', 1 ch
  RelightWeights weights;
  std::string weights_why;
  size_t sky_pixels = 0;    // recoloured sky pixels
  double shadow_fraction = 0;  // of covered pixels with v' < 0.5
  RelightTimings timings;
};

class ViewRelighter {
 public:
  // `sky_min_blue_fraction`: the environment stage's colour sky detector (EnvMapOptions).
  ViewRelighter(RelightViewInputs inputs, LightingModel model, VisibilityFunction visibility,
                double sky_min_blue_fraction = 0.345);

  // Throws Error for a sun at or below the horizon, or a zero / non-finite direction.
  RelightResult Relight(const Eigen::Vector3d& sun_direction, SunRadiance sun_radiance = SunRadiance::kAtmosphere) const;
  Image Visibility(const Eigen::Vector3d& sun_direction) const;
  RelightWeights Weights(const Eigen::Vector3d& sun_direction, SunRadiance sun_radiance,
                         std::string* why = nullptr) const;

  const std::string& name() const { return inputs_.name; }
  int width() const { return inputs_.photo.width(); }
  int height() const { return inputs_.photo.height(); }
  const LightingModel& model() const { return model_; }
  // inputs().normal_world: the effective normals S_sun' = L_sun · max(0, n·ω') is taken from.
  const RelightViewInputs& inputs() const { return inputs_; }
  // Pixels whose layers measured a sun cosine the proxy's normal does not give (MeasuredSunNormals).
  size_t measured_cosine_pixels() const { return measured_.size(); }

 private:
  Eigen::Vector3d CheckedSun(const Eigen::Vector3d& sun_direction) const;
  void ComputeVisibility(const Eigen::Vector3d& sun, Image* visibility, NewSunStats* stats) const;
  void RecolourSky(const Eigen::Vector3d& sun, Image* radiance) const;

  // A pixel that took an effective normal: where the proxy's normal faces away from ω' the
  // visibility function returns v' = 0 by the attached-shadow convention, which says nothing about
  // the measured surface; v' is then the layers' v while n_e still faces the sun (like the delta
  // visibility, a shadow no geometry explains stays as photographed).
  struct MeasuredPixel {
    int pixel;
    Eigen::Vector3f proxy_normal;
    float visibility;  // the layers' v
  };

  RelightViewInputs inputs_;
  std::vector<MeasuredPixel> measured_;
  LightingModel model_;
  RelightWeightModel weight_model_;
  std::vector<Eigen::Vector3f> sky_before_;      // the sky table's model radiance for the photographed sun
  VisibilityFunction visibility_;
  std::vector<int> sky_pixels_;                  // pixel indices of the photo's sky
  std::vector<Eigen::Vector2f> sky_coordinates_;  // their view directions in the sky table's (θ, φ) cells
};

}  // namespace sunshift
