#include "io/atomic_file.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <iterator>

#include "core/error.h"
#include "testing/temp_dir.h"

namespace sunshift {
namespace {

namespace fs = std::filesystem;
constexpr long kDeadPid = (1L << 22) + 1;  // above the default pid_max: no such process

std::string Slurp(const std::string& path) {
  std::ifstream file(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(file), std::istreambuf_iterator<char>());
}

TEST(AtomicFile, WritesThroughATemporaryAndLeavesNoneBehind) {
  testing::TempDir dir;
  std::string seen;
  WriteAtomically(dir.File("sub/out.exr"), [&](const std::string& temporary) {
    seen = fs::path(temporary).filename().string();
    std::ofstream(temporary) << "data";
  });
  EXPECT_EQ(seen.rfind(".out.tmp" + std::to_string(getpid()) + "_", 0), 0u) << seen;
  EXPECT_EQ(seen.substr(seen.size() - 4), ".exr");
  EXPECT_EQ(Slurp(dir.File("sub/out.exr")), "data");
  EXPECT_EQ(std::distance(fs::directory_iterator(dir.path() / "sub"), fs::directory_iterator()), 1);
}

TEST(AtomicFile, AFailedWriteRemovesItsTemporaryAndKeepsTheOldFile) {
  testing::TempDir dir;
  const std::string path = dir.Write("a.json", "old");
  EXPECT_THROW(WriteAtomically(path, [](const std::string& temporary) {
                 std::ofstream(temporary) << "half";
                 throw Error("disk full");
               }),
               Error);
  EXPECT_EQ(Slurp(path), "old");
  EXPECT_EQ(std::distance(fs::directory_iterator(dir.path()), fs::directory_iterator()), 1);
}

TEST(AtomicFile, RemovesTemporariesOfDeadProcessesOnly) {
  testing::TempDir dir;
  const std::string dead = Format(".front.tmp", kDeadPid, "_0.exr");
  const std::string dead_no_ext = Format(".notes.tmp", kDeadPid, "_12");
  const std::string live = Format(".back.tmp", getppid(), "_3.exr");  // the parent: alive
  const std::string own = Format(".side.tmp", getpid(), "_1.exr");    // this process: in progress
  const std::string lookalikes[] = {Format("front.tmp", kDeadPid, "_0.exr"),   // not hidden
                                    Format(".front.tmpX", kDeadPid, "_0.exr"),  // not a pid
                                    Format(".front.tmp", kDeadPid, ".exr"),     // no counter
                                    "front.exr"};
  for (const std::string& name : {dead, dead_no_ext, live, own}) dir.Write(name, "x");
  for (const std::string& name : lookalikes) dir.Write(name, "x");
  dir.Write(Format("sub/.front.tmp", kDeadPid, "_0.exr"), "x");  // below the folder: not swept
  EXPECT_EQ(RemoveStaleTemporaries(dir.path().string()), 2u);
  EXPECT_FALSE(fs::exists(dir.File(dead)));
  EXPECT_FALSE(fs::exists(dir.File(dead_no_ext)));
  EXPECT_TRUE(fs::exists(dir.File(live)));
  EXPECT_TRUE(fs::exists(dir.File(own)));
  for (const std::string& name : lookalikes) EXPECT_TRUE(fs::exists(dir.File(name))) << name;
  EXPECT_TRUE(fs::exists(dir.File(Format("sub/.front.tmp", kDeadPid, "_0.exr"))));
  EXPECT_EQ(RemoveStaleTemporaries(dir.File("missing-folder")), 0u);
}

TEST(AtomicFile, TheFirstWriteIntoAFolderSweepsIt) {
  testing::TempDir dir;
  const std::string stale = dir.Write(Format("layers/.front.tmp", kDeadPid, "_0.exr"), "half");
  WriteTextAtomically(dir.File("layers/side.json"), "{}");
  EXPECT_FALSE(fs::exists(stale));
  // Later writes in the same process do not sweep again (one directory scan per folder).
  const std::string later = dir.Write(Format("layers/.back.tmp", kDeadPid, "_0.exr"), "half");
  WriteTextAtomically(dir.File("layers/other.json"), "{}");
  EXPECT_TRUE(fs::exists(later));
}

}  // namespace
}  // namespace sunshift
