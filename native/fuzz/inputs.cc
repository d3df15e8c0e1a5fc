#include "inputs.h"

#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <sstream>

#include "core/error.h"
#include "io/mesh_io.h"

namespace sunshift::fuzz {

Mesh LoadMeshInput(const uint8_t* data, size_t size, const std::string& scratch_folder) {
  const std::string bytes(reinterpret_cast<const char*>(data), size);
  const bool ply = bytes.rfind("ply", 0) == 0;
  const std::string path = (std::filesystem::path(scratch_folder) /
                            Format("sunshift_fuzz_mesh_", getpid(), ply ? ".ply" : ".obj")).string();
  struct RemoveOnExit {
    const std::string& path;
    ~RemoveOnExit() {
      std::error_code ec;
      std::filesystem::remove(path, ec);
    }
  } remove_on_exit{path};
  {
    std::ofstream file(path, std::ios::binary | std::ios::trunc);
    file << bytes;
    if (!file.flush()) throw InternalError(Format(path, ": cannot write the fuzz input"));
  }
  return ReadMesh(path);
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
