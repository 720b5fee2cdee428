#include "vo/spill_file.h"

#include <gtest/gtest.h>

#include <cstdint>
#include <random>
#include <stdexcept>
#include <string>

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
