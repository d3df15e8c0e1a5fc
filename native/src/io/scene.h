// A scene folder (DESIGN.md "Scene folder"): scene.json, images, a COLMAP text model, the proxy.
#pragma once

#include <Eigen/Core>
#include <istream>
#include <optional>
#include <string>
#include <vector>

#include "core/progress.h"
#include "geometry/camera.h"
#include "geometry/mesh.h"
#include "io/image_io.h"

namespace sunshift {

// The sun as scene.json gives it: one of three forms.
struct SunSpec {
  enum class Kind { kDirection, kTwoPoints, kSolarPosition };
  Kind kind = Kind::kDirection;
  Eigen::Vector3d direction = Eigen::Vector3d::Zero();     // towards the sun, world frame
  Eigen::Vector3d shadow_point = Eigen::Vector3d::Zero();  // a point in cast shadow ...
  Eigen::Vector3d caster_point = Eigen::Vector3d::Zero();  // ... and the point that casts it
  double latitude_deg = 0.0, longitude_deg = 0.0;          // degrees north, degrees east
  std::string time;                                        // ISO-8601 with a UTC offset
  Eigen::Vector3d north = Eigen::Vector3d::UnitY();        // horizontal north, for the solar position
  std::optional<Eigen::Vector3d> color;                    // known L_sun (shading units): skips stage 4
};

// Unit vector towards the sun. Throws Error for a zero or non-finite vector, coincident points,
// or a sun at or below the horizon (up · ω ≤ 0): such a sun casts no usable shadows.
Eigen::Vector3d ResolveSunDirection(const SunSpec& sun, const Eigen::Vector3d& up,
                                    const std::string& context);

struct View {
  std::string name;        // image file stem: "view_000" for images/view_000.exr
  std::string image_path;  // absolute or relative to the working directory
  Camera camera;
  LoadedImage image;       // linear RGB + valid mask (empty unless the images were loaded)
};

struct Scene {
  std::string root;                  // the scene folder
  std::vector<View> views;           // in images.txt order
  Mesh proxy;
  std::string proxy_path;
  Eigen::Vector3d up = Eigen::Vector3d::UnitZ();
  SunSpec sun;
  Eigen::Vector3d sun_direction = Eigen::Vector3d::Zero();  // resolved, unit, towards the sun
  ColorSpace integer_color_space = ColorSpace::kSrgb;
  std::optional<std::string> gt_path;  // the ground-truth folder, when the scene has one
};

// What scene.json says, validated and resolved; paths are joined to the scene folder.
struct SceneFile {
  std::string images_dir, colmap_dir, proxy_path;
  Eigen::Vector3d up = Eigen::Vector3d::UnitZ();               // normalised
  SunSpec sun;
  Eigen::Vector3d sun_direction = Eigen::Vector3d::Zero();     // resolved, unit, towards the sun
  ColorSpace integer_color_space = ColorSpace::kSrgb;
  std::optional<std::string> gt_path;
};

// Parses and validates scene.json text (LoadScene's first step; the fuzz target feeds it bytes).
// json_path only names the text in errors. Throws Error for invalid JSON, missing or mistyped
// fields, an unknown format or colour space, or an unusable sun.
SceneFile ParseSceneFile(std::istream& text, const std::string& folder, const std::string& json_path);

struct SceneLoadOptions {
  bool load_images = true;  // false: check headers only (sizes against cameras)
};

// Loads and validates everything; the first problem found throws Error naming its file.
Scene LoadScene(const std::string& folder, const SceneLoadOptions& options = {},
                const Progress& progress = Progress());

}  // namespace sunshift
