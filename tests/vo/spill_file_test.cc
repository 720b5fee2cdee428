#include "vo/spill_file.h"

#include <gtest/gtest.h>

#include <cstdint>
#include <filesystem>
#include <fstream>
#include <random>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "support/test_support.h"

namespace pavemap {
namespace {

// Records of random sizes appended through a buffer much smaller than some of them, some
// overwritten in place (in the file or still in the buffer): every read must return what a
// plain byte string holding the same writes returns.
TEST(SpillFileTest, ReadsBackWhatWasAppendedAndOverwritten) {
  SpillFile file(64);
  std::string model;
  std::mt19937 rng(7);
  std::uniform_int_distribution<int> size(0, 200);
  std::vector<std::pair<uint64_t, size_t>> records;
  for (int r = 0; r < 300; ++r) {
    std::string bytes(size(rng), '\0');
    for (char& c : bytes) c = static_cast<char>(rng());
    const uint64_t offset = file.Append(bytes.data(), bytes.size());
    ASSERT_EQ(offset, model.size());
    model += bytes;
    records.emplace_back(offset, bytes.size());
    if (r % 5 == 4) {
      // Overwrite a random earlier record's middle.
      const auto& [at, length] = records[rng() % records.size()];
      if (length < 2) continue;
      std::string patch(length / 2, '\0');
      for (char& c : patch) c = static_cast<char>(rng());
      file.WriteAt(at + 1, patch.data(), patch.size());
      model.replace(at + 1, patch.size(), patch);
    }
  }
  ASSERT_EQ(file.size(), model.size());
  EXPECT_FALSE(file.memory_only());
  EXPECT_LT(file.buffered_bytes(), 64u + 200u);  // the rest is in the file
  for (const auto& [at, length] : records) {
    std::string read(length, '\0');
    file.Read(at, read.data(), length);
    ASSERT_EQ(read, model.substr(at, length)) << "record at " << at;
  }
  // A read across the file/buffer boundary, and the whole content at once.
  std::string all(model.size(), '\0');
  file.Read(0, all.data(), all.size());
  EXPECT_EQ(all, model);
}

TEST(SpillFileTest, RejectsRangesBeyondTheEnd) {
  SpillFile file(16);
  const char bytes[10] = {1, 2, 3, 4, 5, 6, 7, 8, 9, 10};
  file.Append(bytes, sizeof(bytes));
  char read[4];
  EXPECT_THROW(file.Read(8, read, 4), std::logic_error);
  EXPECT_THROW(file.WriteAt(7, read, 4), std::logic_error);
  file.Read(6, read, 4);
  EXPECT_EQ(read[3], 10);
}

}  // namespace
}  // namespace pavemap

namespace pavemap {
namespace {

// The file system type of `dir` from /proc/mounts (the longest mount point containing it),
// independent of the statfs the code uses.
std::string FileSystemTypeFromMounts(const std::string& dir) {
  const std::string path = std::filesystem::canonical(dir).string();
  std::ifstream mounts("/proc/mounts");
  std::string device, mount_point, type, rest, best_type;
  size_t best_length = 0;
  while (mounts >> device >> mount_point >> type && std::getline(mounts, rest)) {
    const bool contains = path == mount_point || mount_point == "/" ||
                          path.rfind(mount_point + "/", 0) == 0;
    if (contains && mount_point.size() >= best_length) {
      best_length = mount_point.size();
      best_type = type;
    }
  }
  return best_type;
}

// A spill file in a RAM-backed $TMPDIR says so (its bytes take memory: the rig-stereo
// prefetch then keeps to its small budget); one on disk does not. Both read back alike.
TEST(SpillFileTest, SaysWhenItsFileLiesInRam) {
  const std::vector<std::pair<std::string, bool>> cases = {
      {"/dev/shm", true}, {std::filesystem::current_path().string(), false}};
  int checked = 0;
  for (const auto& [dir, ram] : cases) {
    const std::string type =
        std::filesystem::is_directory(dir) ? FileSystemTypeFromMounts(dir) : std::string();
    const bool is_ram = type == "tmpfs" || type == "ramfs";
    if (type.empty() || is_ram != ram) continue;  // not what this case needs on this machine
    const testing::ScopedEnv tmpdir("TMPDIR", dir);
    EXPECT_EQ(SpillDirectory(), dir);
    EXPECT_EQ(IsRamBackedDirectory(dir), ram) << dir << " (" << type << ")";
    SpillFile file(8);
    const char bytes[20] = {1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20};
    EXPECT_FALSE(file.in_ram());  // no file yet
    file.Append(bytes, 12);
    file.Append(bytes + 12, 8);  // flushes the first 12 bytes: the file exists now
    if (file.memory_only()) continue;  // no file could be made there (permissions)
    EXPECT_EQ(file.in_ram(), ram) << dir << " (" << type << ")";
    char read[20];
    file.Read(0, read, sizeof(read));
    EXPECT_EQ(std::string(read, sizeof(read)), std::string(bytes, sizeof(bytes)));
    ++checked;
  }
  if (checked == 0) GTEST_SKIP() << "neither a tmpfs /dev/shm nor a disk working directory here";
}

}  // namespace
}  // namespace pavemap
