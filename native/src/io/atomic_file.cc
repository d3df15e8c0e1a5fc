#include "io/atomic_file.h"

#include <signal.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <regex>
#include <set>
#include <system_error>

#include "core/error.h"

namespace sunshift {
namespace {

// Once per folder and process: the first write into a folder sweeps it.
void SweepOnce(const std::filesystem::path& folder) {
  static std::mutex mutex;
  static std::set<std::string> swept;
  {
    const std::lock_guard<std::mutex> lock(mutex);
    if (!swept.insert(std::filesystem::absolute(folder).lexically_normal().string()).second) return;
  }
  RemoveStaleTemporaries(folder.string());
}

}  // namespace

size_t RemoveStaleTemporaries(const std::string& folder) {
  namespace fs = std::filesystem;
  // The names WriteAtomically gives: ".<stem>.tmp<pid>_<counter><ext>".
  static const std::regex temporary(R"(^\..+\.tmp([0-9]{1,9})_[0-9]+(\.[^.]*)?$)");
  size_t removed = 0;
  std::error_code ec;
  for (fs::directory_iterator it(folder.empty() ? "." : folder, ec), end; !ec && it != end; it.increment(ec)) {
    std::error_code entry_ec;
    if (!it->is_regular_file(entry_ec)) continue;
    const std::string name = it->path().filename().string();
    std::smatch match;
    if (!std::regex_match(name, match, temporary)) continue;
    const long pid = std::stol(match[1].str());
    // kill(pid, 0) fails with ESRCH only when no such process exists (EPERM: it exists, not ours).
    if (pid == getpid() || pid <= 0 || kill(static_cast<pid_t>(pid), 0) == 0 || errno != ESRCH) continue;
    if (fs::remove(it->path(), entry_ec)) ++removed;
  }
  return removed;
}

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
  SweepOnce(target.has_parent_path() ? target.parent_path() : fs::path("."));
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
