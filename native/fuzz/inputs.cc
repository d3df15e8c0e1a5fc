#include "inputs.h"

#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <sstream>

#include "core/error.h"
#include "io/mesh_io.h"

namespace sunshift::fuzz {

namespace {

// The input as a file in the scratch folder, removed when this goes out of scope.
class ScratchFile {
 public:
  ScratchFile(const std::string& bytes, const std::string& folder, const std::string& name)
      : path_((std::filesystem::path(folder) / Format("sunshift_fuzz_", getpid(), "_", name)).string()) {
    std::ofstream file(path_, std::ios::binary | std::ios::trunc);
    file << bytes;
    if (!file.flush()) throw InternalError(Format(path_, ": cannot write the fuzz input"));
  }
  ~ScratchFile() {
    std::error_code ec;
    std::filesystem::remove(path_, ec);
  }
  ScratchFile(const ScratchFile&) = delete;
  ScratchFile& operator=(const ScratchFile&) = delete;
  const std::string& path() const { return path_; }

 private:
  std::string path_;
};

}  // namespace

Mesh LoadMeshInput(const uint8_t* data, size_t size, const std::string& scratch_folder) {
  const std::string bytes(reinterpret_cast<const char*>(data), size);
  const ScratchFile file(bytes, scratch_folder, bytes.rfind("ply", 0) == 0 ? "mesh.ply" : "mesh.obj");
  return ReadMesh(file.path());
}

LoadedImage LoadImageInput(const uint8_t* data, size_t size, const std::string& scratch_folder) {
  const std::string bytes(reinterpret_cast<const char*>(data), size);
  const auto starts = [&](const char* magic, size_t n) { return bytes.compare(0, n, magic, n) == 0; };
  const char* ext = starts("\x76\x2f\x31\x01", 4)                  ? "exr"
                    : starts("\x89PNG", 4)                           ? "png"
                    : starts("\xff\xd8", 2)                          ? "jpg"
                    : starts("II*\0", 4) || starts("MM\0*", 4)        ? "tif"
                                                                     : "exr";
  const ScratchFile file(bytes, scratch_folder, Format("image.", ext));
  const ImageHeader header = ReadImageHeader(file.path());
  const bool small = static_cast<long long>(header.width) * header.height <= (1LL << 20);
  return ReadImageRgb(file.path(), ColorSpace::kSrgb, small ? header.width : 64, small ? header.height : 48);
}

std::vector<ColmapImage> LoadColmapInput(const uint8_t* data, size_t size) {
  const std::string bytes(reinterpret_cast<const char*>(data), size);
  const size_t split = bytes.find('\0');
  std::istringstream cameras(bytes.substr(0, split));
  std::istringstream images(split == std::string::npos ? std::string() : bytes.substr(split + 1));
  return ParseColmapText(cameras, "cameras.txt", images, "images.txt");
}

SceneFile LoadSceneJsonInput(const uint8_t* data, size_t size) {
  std::istringstream text(std::string(reinterpret_cast<const char*>(data), size));
  return ParseSceneFile(text, "scene", "scene.json");
}

std::string ScratchFolder() {
  std::error_code ec;
  if (std::filesystem::is_directory("/dev/shm", ec)) return "/dev/shm";
  return std::filesystem::temp_directory_path().string();
}

}  // namespace sunshift::fuzz
