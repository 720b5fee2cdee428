#pragma once

// Per-frame lists of fixed-size records that are appended while a flight is tracked and read
// back once at its end: the VO's tracked-frame observations, which the full BA re-estimates
// the frames from. They are ~13 KB per tracked frame for the whole flight (~230 MB at 18 000
// frames), so all but the newest `buffer_records` live in an unlinked temporary file (a
// SpillFile, in $TMPDIR; gone when the store is destroyed, also by a crash): the memory then
// does not grow with the flight. If the file cannot be created or written, the records stay in
// memory (memory_only() says so) with the same contents, so results never depend on it.
//
//   FrameRecordStore<Record> store;
//   store.AddFrame();  store.Append(record); ...      // frame 0, then frame 1, ...
//   store.ForEach(frame, [](const Record& r) {...});   // in the order appended

#include <algorithm>
#include <cstdint>
#include <stdexcept>
#include <type_traits>
#include <vector>

#include "vo/spill_file.h"

namespace pavemap {

template <typename Record>
class FrameRecordStore {
  static_assert(std::is_trivially_copyable<Record>::value,
                "records are written to the file as bytes");

 public:
  // 1 << 16 records of 20 bytes: 1.25 MiB in memory.
  explicit FrameRecordStore(size_t buffer_records = 1 << 16)
      : records_(std::max<size_t>(1, buffer_records) * sizeof(Record)) {}
  FrameRecordStore(const FrameRecordStore&) = delete;
  FrameRecordStore& operator=(const FrameRecordStore&) = delete;

  // Opens the next frame's (empty) record list; frames are numbered 0, 1, ... in order.
  void AddFrame() { spans_.push_back({total_, 0}); }
  void ReserveFrames(size_t num_frames) { spans_.reserve(num_frames); }
  size_t num_frames() const { return spans_.size(); }
  uint64_t num_records() const { return total_; }
  // Records held in memory (the rest are in the file).
  size_t num_buffered() const { return records_.buffered_bytes() / sizeof(Record); }
  bool memory_only() const { return records_.memory_only(); }

  // Appends a record to the newest frame's list (AddFrame first).
  void Append(const Record& record) {
    if (spans_.empty()) throw std::logic_error("FrameRecordStore::Append before AddFrame");
    records_.Append(&record, sizeof(Record));
    ++total_;
    ++spans_.back().count;
  }

  // visit(record) for each record of `frame`, in the order appended. Throws
  // std::runtime_error when the temporary file cannot be read back.
  template <typename Visit>
  void ForEach(size_t frame, Visit&& visit) const {
    const Span& span = spans_.at(frame);
    if (span.count == 0) return;
    std::vector<Record> scratch(span.count);
    records_.Read(span.first * sizeof(Record), scratch.data(), scratch.size() * sizeof(Record));
    for (const Record& record : scratch) visit(record);
  }

 private:
  struct Span {
    uint64_t first = 0;  // index of the frame's first record in the whole sequence
    uint64_t count = 0;
  };

  SpillFile records_;        // every record, in the order appended
  std::vector<Span> spans_;  // per frame
  uint64_t total_ = 0;
};

}  // namespace pavemap
