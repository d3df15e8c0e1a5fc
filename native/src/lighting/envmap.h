// Stage 2, environment (thesis §3.2, DESIGN.md stage 2): a lat-long map of the light arriving from
// beyond the proxy, from the photo pixels the proxy does not cover; sky pixels told apart by
// colour above the horizon (the proxy's main plane); the unseen sky filled by a fitted model
// (single-scattering atmosphere by default, Perez/Preetham as DESIGN.md stage 2 names on request;
// Preetham is fitted either way); holes below the horizon filled by diffusion.
#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

#include "core/image.h"
#include "core/progress.h"
#include "geometry/mesh.h"
#include "geometry/view_maps.h"
#include "io/scene.h"
#include "lighting/sky_model.h"

namespace sunshift {

struct MainPlaneOptions {
  double inlier_distance = 0.01;  // fraction of the bounding-box diagonal
  double max_tilt_deg = 30.0;     // the plane's normal must be within this of scene "up"
  int iterations = 300;           // RANSAC hypotheses (deterministic from seed)
  uint64_t seed = 1;
};

struct MainPlane {
  Eigen::Vector3d normal = Eigen::Vector3d::UnitZ();  // unit, on the side of scene "up"
  double offset = 0.0;                                 // plane: normal · x = offset
  double inlier_area_fraction = 0.0;                   // of the proxy's surface area
  bool found = false;                                  // false: fell back to scene "up"
};

// The dominant near-horizontal plane of the proxy (ground): RANSAC over triangles weighted by
// area. Falls back to scene "up" through the lowest vertex when no plane holds >= 5 % of the area.
MainPlane FindMainPlane(const Mesh& mesh, const Eigen::Vector3d& up, const MainPlaneOptions& options = {});

struct EnvMapOptions {
  int width = 256;   // lat-long resolution: width = 2 x height
  int height = 128;
  // Colour sky detector: blue dominates (b >= r and b >= g) and b / (r + g + b) above this.
  double sky_min_blue_fraction = 0.345;
  double sun_exclusion_deg = 5.0;  // texels this close to the sun are not sky samples (disc, glare)
  // Second detector pass (see BuildEnvironmentMap): an observed non-blue texel above the horizon
  // is sky when its luminance is within this factor of the fitted model's and its rg chromaticity
  // within sky_model_max_chroma_distance; <= 1 turns the pass off.
  double sky_model_agreement = 1.5;
  double sky_model_max_chroma_distance = 0.05;
  SkyFitOptions sky_fit;
  // The model that fills the sky no photo sees. kAtmosphere (default): the single-scattering sky
  // of lighting/atmosphere.h fitted to the observed sky texels; on the courtyard the unseen dome
  // comes out est/GT 1.03/1.03/0.99 instead of Preetham's 0.72/0.90/0.96 (issue 4). Preetham's fit
  // is made either way: the sky detector's second pass and the relighting weights use its T.
  enum class UnseenSky { kAtmosphere, kPreetham };
  UnseenSky unseen_sky = UnseenSky::kAtmosphere;
  AtmosphereFitOptions atmosphere_fit;
  // Observed texels below the horizon count as distant ground only down to this depression angle;
  // steeper ones are refilled by the diffusion (see FillBelowHorizon).
  double distant_ground_deg = 10.0;
  double diffusion_tolerance = 1e-5;  // max change per sweep, relative to the mean radiance
  int diffusion_max_iterations = 4000;
};

struct EnvironmentMap {
  int width = 0, height = 0;
  Eigen::Matrix3d frame = Eigen::Matrix3d::Identity();  // columns: tangent, bitangent, up (horizon normal)
  Image radiance;   // linear RGB per texel
  Mask sky;         // 1: sky (observed by colour, or filled by the sky model)
  Mask observed;    // 1: a photo pixel landed here
  SkyFit sky_fit;   // the fitted Perez/Preetham model
  AtmosphereSkyFit atmosphere_fit;  // the fitted single-scattering model (when unseen_sky asks for it)
  bool atmosphere_used = false;     // true: the unseen sky is atmosphere_fit, else sky_fit (or constant)
  bool sky_model_used = false;  // false: too few sky texels; unseen sky = mean observed sky colour
  int diffusion_iterations = 0;
  double diffusion_residual = 0.0;  // last max change, relative to the mean radiance
  bool diffusion_converged = true;  // residual below diffusion_tolerance (or nothing to fill)
  size_t observed_sky_texels = 0, observed_texels = 0;
  size_t model_detected_sky_texels = 0;  // of observed_sky_texels, added by the model-agreement pass

  int TexelIndex(const Eigen::Vector3d& direction) const;
  Eigen::Vector3d Direction(int x, int y) const;  // texel centre direction
};

// Fills the texels below the horizon that are not observed within options.distant_ground_deg of
// it by Laplace diffusion from the observed ones there; the sky is not a boundary (zero flux
// through the horizon), so sky radiance does not leak into the ground. Starts from the mean of the known
// texels below the horizon, or `fallback` when there are none. Sets diffusion_iterations,
// diffusion_residual (last max change relative to the mean radiance of the map) and
// diffusion_converged (false: stopped at diffusion_max_iterations above the tolerance).
void FillBelowHorizon(EnvironmentMap* env, const Eigen::Vector3d& fallback, const EnvMapOptions& options = {});

EnvironmentMap BuildEnvironmentMap(const std::vector<View>& views, const std::vector<ViewMaps>& maps,
                                   const Eigen::Vector3d& sun_direction, const Eigen::Vector3d& horizon_normal,
                                   const EnvMapOptions& options = {}, const Progress& progress = Progress());

}  // namespace sunshift
