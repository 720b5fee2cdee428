#include "vo/frame_record_store.h"

#include <gtest/gtest.h>

#include <cstdint>
#include <random>
#include <vector>

namespace pavemap {
namespace {

struct TestRecord {
  int32_t id = 0;
  float value = 0.0f;
  int8_t flag = 0;
};

// Frames of random sizes (some empty); records whose content names their frame and position.
std::vector<std::vector<TestRecord>> MakeFrames(unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_int_distribution<int> size(0, 40);
  std::vector<std::vector<TestRecord>> frames(60);
  for (size_t f = 0; f < frames.size(); ++f) {
    const int n = f % 7 == 3 ? 0 : size(rng);
    for (int k = 0; k < n; ++k) {
      frames[f].push_back({static_cast<int32_t>(f * 1000 + k), 0.25f * k,
                           static_cast<int8_t>(k % 3)});
    }
  }
  return frames;
}

void ExpectSameRecords(const FrameRecordStore<TestRecord>& store,
                       const std::vector<std::vector<TestRecord>>& frames) {
  ASSERT_EQ(store.num_frames(), frames.size());
  for (size_t f = 0; f < frames.size(); ++f) {
    std::vector<TestRecord> read;
    store.ForEach(f, [&read](const TestRecord& record) { read.push_back(record); });
    ASSERT_EQ(read.size(), frames[f].size()) << "frame " << f;
    for (size_t k = 0; k < read.size(); ++k) {
      EXPECT_EQ(read[k].id, frames[f][k].id);
      EXPECT_EQ(read[k].value, frames[f][k].value);
      EXPECT_EQ(read[k].flag, frames[f][k].flag);
    }
  }
}

// A small buffer puts most records in the file, and frames straddle the file/memory border;
// reading back must give every frame's records in order, also while frames are still added.
TEST(FrameRecordStoreTest, SpilledRecordsReadBackExactly) {
  const std::vector<std::vector<TestRecord>> frames = MakeFrames(5);
  for (size_t buffer : {1, 7, 64, 1 << 16}) {
    FrameRecordStore<TestRecord> store(buffer);
    uint64_t total = 0;
    for (size_t f = 0; f < frames.size(); ++f) {
      store.AddFrame();
      for (const TestRecord& record : frames[f]) store.Append(record);
      total += frames[f].size();
      EXPECT_LT(store.num_buffered(), std::max<size_t>(buffer, 1) + 1);
    }
    EXPECT_EQ(store.num_records(), total);
    EXPECT_FALSE(store.memory_only());
    if (buffer < total) {
      EXPECT_LT(store.num_buffered(), total);  // the rest is in the file
    }
    ExpectSameRecords(store, frames);
    ExpectSameRecords(store, frames);  // read twice (the VO's count and write passes)
  }
}

TEST(FrameRecordStoreTest, ReadsWhileAppending) {
  const std::vector<std::vector<TestRecord>> frames = MakeFrames(9);
  FrameRecordStore<TestRecord> store(5);
  std::vector<std::vector<TestRecord>> so_far;
  for (const std::vector<TestRecord>& frame : frames) {
    store.AddFrame();
    for (const TestRecord& record : frame) store.Append(record);
    so_far.push_back(frame);
    ExpectSameRecords(store, so_far);
  }
}

TEST(FrameRecordStoreTest, ContractViolations) {
  FrameRecordStore<TestRecord> store;
  EXPECT_THROW(store.Append({}), std::logic_error);
  store.AddFrame();
  EXPECT_THROW(store.ForEach(1, [](const TestRecord&) {}), std::out_of_range);
}

}  // namespace
}  // namespace pavemap
