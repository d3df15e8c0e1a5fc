#include "io/colmap.h"

#include <filesystem>
#include <fstream>
#include <iomanip>
#include <set>
#include <sstream>

#include "core/error.h"
#include "io/atomic_file.h"

namespace sunshift {
namespace {

std::string Trim(const std::string& s) {
  const size_t b = s.find_first_not_of(" \t\r\n");
  if (b == std::string::npos) return "";
  const size_t e = s.find_last_not_of(" \t\r\n");
  return s.substr(b, e - b + 1);
}

// Parses the whole token as a number; anything else (empty, trailing junk, nan text) is an error.
template <typename T>
T ParseNumber(const std::string& token, const std::string& where, const char* what) {
  std::istringstream in(token);
  in.imbue(std::locale::classic());
  T value{};
  in >> value;
  if (in.fail() || !in.eof())
    throw Error(Format(where, ": expected ", what, ", got '", token, "'"));
  return value;
}

std::vector<std::string> Tokens(const std::string& line) {
  std::istringstream in(line);
  std::vector<std::string> tokens;
  std::string token;
  while (in >> token) tokens.push_back(token);
  return tokens;
}

struct Intrinsics {
  CameraModel model;
  int width, height;
  std::vector<double> params;
};

std::map<int, Intrinsics> ReadCameras(std::istream& file, const std::string& path) {
  std::map<int, Intrinsics> cameras;
  std::string line;
  for (int number = 1; std::getline(file, line); ++number) {
    line = Trim(line);
    if (line.empty() || line[0] == '#') continue;
    const std::string where = Format(path, ":", number);
    const std::vector<std::string> t = Tokens(line);
    if (t.size() < 4)
      throw Error(Format(where, ": expected CAMERA_ID MODEL WIDTH HEIGHT PARAMS[]"));
    const int id = ParseNumber<int>(t[0], where, "an integer camera id");
    Intrinsics intrinsics;
    try {
      intrinsics.model = CameraModelFromName(t[1]);
    } catch (const Error& e) {
      throw Error(Format(where, ": ", e.what()));
    }
    intrinsics.width = ParseNumber<int>(t[2], where, "an integer width");
    intrinsics.height = ParseNumber<int>(t[3], where, "an integer height");
    for (size_t k = 4; k < t.size(); ++k)
      intrinsics.params.push_back(ParseNumber<double>(t[k], where, "a number"));
    // Validate now so the error points at this line.
    Camera(intrinsics.model, intrinsics.width, intrinsics.height, intrinsics.params,
           Eigen::Quaterniond::Identity(), Eigen::Vector3d::Zero(), where);
    if (!cameras.emplace(id, intrinsics).second)
      throw Error(Format(where, ": duplicate camera id ", id));
  }
  if (cameras.empty()) throw Error(Format(path, ": no cameras"));
  return cameras;
}

}  // namespace

std::vector<ColmapImage> ReadColmapText(const std::string& folder) {
  namespace fs = std::filesystem;
  const std::string cameras_path = (fs::path(folder) / "cameras.txt").string();
  const std::string images_path = (fs::path(folder) / "images.txt").string();
  std::ifstream cameras(cameras_path);
  if (!cameras) throw Error(Format(cameras_path, ": file not found or unreadable"));
  std::ifstream images(images_path);
  if (!images) throw Error(Format(images_path, ": file not found or unreadable"));
  return ParseColmapText(cameras, cameras_path, images, images_path);
}

std::vector<ColmapImage> ParseColmapText(std::istream& cameras_text, const std::string& cameras_path,
                                         std::istream& file, const std::string& images_path) {
  const std::map<int, Intrinsics> cameras = ReadCameras(cameras_text, cameras_path);
  std::vector<ColmapImage> images;
  std::set<int> ids;
  std::set<std::string> names;
  std::string line;
  int number = 0;
  while (std::getline(file, line)) {
    ++number;
    const std::string trimmed = Trim(line);
    if (trimmed.empty() || trimmed[0] == '#') continue;
    const std::string where = Format(images_path, ":", number);
    // IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME; the name is the rest of the line, so it may
    // hold spaces or non-ASCII characters.
    std::istringstream in(trimmed);
    std::vector<std::string> t(9);
    for (std::string& token : t)
      if (!(in >> token))
        throw Error(Format(where, ": expected IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME"));
    std::string name;
    std::getline(in, name);
    name = Trim(name);
    if (name.empty()) throw Error(Format(where, ": image line has no NAME"));

    ColmapImage image{ParseNumber<int>(t[0], where, "an integer image id"),
                      ParseNumber<int>(t[8], where, "an integer camera id"), name,
                      Camera(CameraModel::kPinhole, 1, 1, {1, 1, 0, 0})};
    const Eigen::Quaterniond q(ParseNumber<double>(t[1], where, "QW"), ParseNumber<double>(t[2], where, "QX"),
                               ParseNumber<double>(t[3], where, "QY"), ParseNumber<double>(t[4], where, "QZ"));
    const Eigen::Vector3d translation(ParseNumber<double>(t[5], where, "TX"),
                                      ParseNumber<double>(t[6], where, "TY"),
                                      ParseNumber<double>(t[7], where, "TZ"));
    const auto intrinsics = cameras.find(image.camera_id);
    if (intrinsics == cameras.end())
      throw Error(Format(where, ": image '", name, "' refers to camera ", image.camera_id,
                         ", which ", cameras_path, " does not define"));
    if (!ids.insert(image.image_id).second)
      throw Error(Format(where, ": duplicate image id ", image.image_id));
    if (!names.insert(name).second) throw Error(Format(where, ": duplicate image name '", name, "'"));
    const Intrinsics& k = intrinsics->second;
    image.camera = Camera(k.model, k.width, k.height, k.params, q, translation, where);
    images.push_back(std::move(image));
    // The POINTS2D line that follows every image line (possibly empty) is not used.
    if (std::getline(file, line)) ++number;
  }
  if (images.empty()) throw Error(Format(images_path, ": no images"));
  return images;
}

void WriteColmapText(const std::string& folder, const std::vector<ColmapImage>& images) {
  namespace fs = std::filesystem;
  std::ostringstream cameras, poses;
  cameras << std::setprecision(17) << "# Camera list with one line of data per camera:\n"
          << "#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n";
  poses << std::setprecision(17) << "# Image list with two lines of data per image:\n"
        << "#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n#   POINTS2D[] as (X, Y, POINT3D_ID)\n";
  std::set<int> written_cameras;
  for (const ColmapImage& image : images) {
    const Camera& c = image.camera;
    if (written_cameras.insert(image.camera_id).second) {
      cameras << image.camera_id << ' ' << CameraModelName(c.model()) << ' ' << c.width() << ' ' << c.height();
      for (double p : c.params()) cameras << ' ' << p;
      cameras << '\n';
    }
    const Eigen::Quaterniond q = c.camera_from_world_quaternion();
    const Eigen::Vector3d t = c.camera_from_world_translation();
    poses << image.image_id << ' ' << q.w() << ' ' << q.x() << ' ' << q.y() << ' ' << q.z() << ' '
          << t.x() << ' ' << t.y() << ' ' << t.z() << ' ' << image.camera_id << ' ' << image.name << "\n\n";
  }
  for (const auto& [name, text] : {std::pair{"cameras.txt", cameras.str()}, std::pair{"images.txt", poses.str()}}) {
    WriteTextAtomically((fs::path(folder) / name).string(), text);
  }
}

}  // namespace sunshift
