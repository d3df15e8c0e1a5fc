// COLMAP's text model: cameras.txt (intrinsics) and images.txt (poses and image names).
// Format: https://colmap.github.io/format.html#text-format
#pragma once

#include <istream>
#include <map>
#include <string>
#include <vector>

#include "geometry/camera.h"

namespace sunshift {

struct ColmapImage {
  int image_id = 0;
  int camera_id = 0;
  std::string name;  // file name relative to the images folder
  Camera camera;     // intrinsics of camera_id with this image's pose
};

// Reads <folder>/cameras.txt and <folder>/images.txt. Errors name the file and line at fault:
// unknown model, wrong parameter count, non-positive focal length, an image naming a missing
// camera id, duplicate image ids or names, malformed numbers.
std::vector<ColmapImage> ReadColmapText(const std::string& folder);

// The same from two streams (the fuzz targets feed bytes); the paths only name the text in errors.
std::vector<ColmapImage> ParseColmapText(std::istream& cameras, const std::string& cameras_path,
                                         std::istream& images, const std::string& images_path);

// Writes the two files (PINHOLE etc. as given, one camera per image), atomically.
void WriteColmapText(const std::string& folder, const std::vector<ColmapImage>& images);

}  // namespace sunshift
