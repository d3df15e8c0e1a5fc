#include "io/atomic_file.h"

#include <atomic>
#include <filesystem>
#include <fstream>
#include <system_error>
#include <unistd.h>

#include "core/error.h"

namespace sunshift {

void WriteAtomically(const std::string& path,
                     const std::function<void(const std::string&)>& write) {
  namespace fs = std::filesystem;
  static std::atomic<unsigned> counter{0};
  const fs::path target(path);
  std::error_code ec;
  if (target.has_parent_path()) {
    fs::create_directories(target.parent_path(), ec);
    if (ec) throw Error(Format(path, ": cannot create folder: ", ec.message()));
  }
  // Keep the extension last: OpenImageIO picks the format from it.
  const fs::path temporary =
      target.parent_path() / Format(".", target.stem().string(), ".tmp", getpid(), "_",
                                    counter++, target.extension().string());
  try {
    write(temporary.string());
  } catch (...) {
    fs::remove(temporary, ec);
    throw;
  }
  fs::rename(temporary, target, ec);
  if (ec) {
    fs::remove(temporary, ec);
    throw Error(Format(path, ": cannot rename the finished file into place: ", ec.message()));
  }
}

void WriteTextAtomically(const std::string& path, const std::string& text) {
  WriteAtomically(path, [&](const std::string& temporary) {
    std::ofstream file(temporary, std::ios::binary);
    file << text;
    if (!file.flush()) throw Error(Format(path, ": write failed"));
  });
}

}  // namespace sunshift
