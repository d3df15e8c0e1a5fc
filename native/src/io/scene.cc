#include "io/scene.h"

#include <nlohmann/json.hpp>

#include <cmath>
#include <filesystem>
#include <algorithm>
#include <fstream>
#include <set>

#include "core/error.h"
#include "io/colmap.h"
#include "io/mesh_io.h"
#include "lighting/solar_position.h"

namespace sunshift {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

constexpr const char* kFormat = "sunshift-scene/1";

const json& Field(const json& object, const char* key, const std::string& where) {
  const auto it = object.find(key);
  if (it == object.end()) throw Error(Format(where, ": missing field '", key, "'"));
  return *it;
}

std::string StringField(const json& object, const char* key, const std::string& where,
                        const std::optional<std::string>& fallback = std::nullopt) {
  if (!object.contains(key) && fallback) return *fallback;
  const json& value = Field(object, key, where);
  if (!value.is_string()) throw Error(Format(where, ": field '", key, "' must be a string"));
  return value.get<std::string>();
}

double NumberField(const json& object, const char* key, const std::string& where) {
  const json& value = Field(object, key, where);
  if (!value.is_number() || !std::isfinite(value.get<double>()))
    throw Error(Format(where, ": field '", key, "' must be a finite number"));
  return value.get<double>();
}

Eigen::Vector3d Vector3Field(const json& object, const char* key, const std::string& where) {
  const json& value = Field(object, key, where);
  if (!value.is_array() || value.size() != 3)
    throw Error(Format(where, ": field '", key, "' must be an array of 3 numbers"));
  Eigen::Vector3d v;
  for (int i = 0; i < 3; ++i) {
    if (!value[i].is_number() || !std::isfinite(value[i].get<double>()))
      throw Error(Format(where, ": field '", key, "' must be an array of 3 finite numbers"));
    v[i] = value[i].get<double>();
  }
  return v;
}

SunSpec ParseSun(const json& sun, const std::string& where) {
  if (!sun.is_object()) throw Error(Format(where, ": field 'sun' must be an object"));
  SunSpec spec;
  if (sun.contains("direction")) {
    spec.kind = SunSpec::Kind::kDirection;
    spec.direction = Vector3Field(sun, "direction", where + " sun");
  } else if (sun.contains("shadow_point") || sun.contains("caster_point")) {
    spec.kind = SunSpec::Kind::kTwoPoints;
    spec.shadow_point = Vector3Field(sun, "shadow_point", where + " sun");
    spec.caster_point = Vector3Field(sun, "caster_point", where + " sun");
  } else if (sun.contains("latitude") || sun.contains("longitude") || sun.contains("time")) {
    spec.kind = SunSpec::Kind::kSolarPosition;
    spec.latitude_deg = NumberField(sun, "latitude", where + " sun");
    spec.longitude_deg = NumberField(sun, "longitude", where + " sun");
    spec.time = StringField(sun, "time", where + " sun");
    if (sun.contains("north")) spec.north = Vector3Field(sun, "north", where + " sun");
  } else {
    throw Error(Format(where, ": field 'sun' needs 'direction', 'shadow_point' + 'caster_point', or "
                              "'latitude' + 'longitude' + 'time'"));
  }
  if (sun.contains("color")) {
    spec.color = Vector3Field(sun, "color", where + " sun");
    if (!(spec.color->minCoeff() > 0.0))
      throw Error(Format(where, ": sun 'color' must be positive in every channel"));
  }
  return spec;
}

std::string ViewName(const std::string& image_name) { return fs::path(image_name).stem().string(); }

}  // namespace

Eigen::Vector3d ResolveSunDirection(const SunSpec& sun, const Eigen::Vector3d& up,
                                    const std::string& context) {
  Eigen::Vector3d direction;
  switch (sun.kind) {
    case SunSpec::Kind::kDirection:
      direction = sun.direction;
      break;
    case SunSpec::Kind::kTwoPoints:
      // ω_sun = normalize(caster − shadow): the sun lies beyond the caster, seen from the shadow.
      direction = sun.caster_point - sun.shadow_point;
      break;
    case SunSpec::Kind::kSolarPosition:
      try {
        direction = SunDirectionFromPosition(ComputeSolarPosition(sun.latitude_deg, sun.longitude_deg, sun.time),
                                             up, sun.north);
      } catch (const Error& e) {
        throw Error(Format(context, ": sun: ", e.what()));
      }
      break;
  }
  const double length = direction.norm();
  if (!std::isfinite(length) || length < 1e-9)
    throw Error(Format(context, ": sun direction is zero or not finite"));
  direction /= length;
  const double elevation_sin = direction.dot(up.normalized());
  if (!(elevation_sin > 1e-6))
    throw Error(Format(context, ": sun is at or below the horizon (elevation ",
                       std::asin(std::clamp(elevation_sin, -1.0, 1.0)) * 180.0 / M_PI, " deg)"));
  return direction;
}

SceneFile ParseSceneFile(std::istream& text, const std::string& folder, const std::string& json_path) {
  json doc;
  try {
    doc = json::parse(text);
  } catch (const json::exception& e) {
    // parse_error, and out_of_range for a number that overflows a double (1e999).
    throw Error(Format(json_path, ": invalid JSON: ", e.what()));
  }
  if (!doc.is_object()) throw Error(Format(json_path, ": top level must be an object"));
  const std::string format = StringField(doc, "format", json_path);
  if (format != kFormat)
    throw Error(Format(json_path, ": format is '", format, "', expected '", kFormat, "'"));

  SceneFile file;
  const fs::path root(folder);
  file.images_dir = (root / StringField(doc, "images", json_path, std::string("images"))).string();
  file.colmap_dir = (root / StringField(doc, "colmap", json_path, std::string("sparse"))).string();
  file.proxy_path = (root / StringField(doc, "proxy", json_path)).string();
  if (doc.contains("up")) file.up = Vector3Field(doc, "up", json_path);
  if (!(file.up.norm() > 1e-9)) throw Error(Format(json_path, ": 'up' must be a non-zero vector"));
  file.up.normalize();
  const std::string space = StringField(doc, "color_space", json_path, std::string("srgb"));
  if (space == "srgb")
    file.integer_color_space = ColorSpace::kSrgb;
  else if (space == "linear")
    file.integer_color_space = ColorSpace::kLinear;
  else
    throw Error(Format(json_path, ": color_space is '", space, "', expected 'linear' or 'srgb'"));
  file.sun = ParseSun(Field(doc, "sun", json_path), json_path);
  file.sun_direction = ResolveSunDirection(file.sun, file.up, json_path);
  if (doc.contains("gt") && !doc["gt"].is_null())
    file.gt_path = (root / StringField(doc, "gt", json_path)).string();
  return file;
}

Scene LoadScene(const std::string& folder, const SceneLoadOptions& options, const Progress& progress) {
  std::error_code ec;
  if (!fs::is_directory(folder, ec)) throw Error(Format(folder, ": scene folder not found"));
  const std::string json_path = (fs::path(folder) / "scene.json").string();
  std::ifstream json_file(json_path);
  if (!json_file) throw Error(Format(json_path, ": file not found or unreadable"));
  const SceneFile file = ParseSceneFile(json_file, folder, json_path);

  Scene scene;
  scene.root = folder;
  const fs::path images_dir(file.images_dir);
  const fs::path colmap_dir(file.colmap_dir);
  scene.proxy_path = file.proxy_path;
  scene.up = file.up;
  scene.integer_color_space = file.integer_color_space;
  scene.sun = file.sun;
  scene.sun_direction = file.sun_direction;
  scene.gt_path = file.gt_path;

  progress.Report("load scene", 0.0);
  scene.proxy = ReadMesh(scene.proxy_path);
  const std::vector<ColmapImage> images = ReadColmapText(colmap_dir.string());
  std::set<std::string> view_names;
  for (size_t i = 0; i < images.size(); ++i) {
    progress.Report("load scene", static_cast<double>(i + 1) / (images.size() + 1));
    const ColmapImage& image = images[i];
    View view{ViewName(image.name), (images_dir / image.name).string(), image.camera, {}};
    if (!view_names.insert(view.name).second)
      throw Error(Format((colmap_dir / "images.txt").string(), ": two images share the view name '",
                         view.name, "' (names must differ in more than their extension)"));
    if (options.load_images) {
      view.image = ReadImageRgb(view.image_path, scene.integer_color_space, image.camera.width(),
                                image.camera.height());
    } else {
      const ImageHeader header = ReadImageHeader(view.image_path);
      if (header.width != image.camera.width() || header.height != image.camera.height())
        throw Error(Format(view.image_path, ": image is ", header.width, "x", header.height,
                           " but its camera is ", image.camera.width(), "x", image.camera.height()));
    }
    scene.views.push_back(std::move(view));
  }
  progress.Report("load scene", 1.0);
  return scene;
}

}  // namespace sunshift
