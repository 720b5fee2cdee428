#pragma once

// Per-frame lists of fixed-size records that are appended while a flight is tracked and read
// back once at its end: the VO's tracked-frame observations, which the full BA re-estimates
// the frames from. They are ~13 KB per tracked frame for the whole flight (~230 MB at 18 000
// frames), so all but the newest `buffer_records` live in an unlinked temporary file (in
// std::filesystem::temp_directory_path(), i.e. $TMPDIR; removed when the store is destroyed,
// also by a crash): the memory then does not grow with the flight. If the file cannot be
// created or written, the records stay in memory (memory_only() says so) with the same
// contents, so results never depend on it.
//
//   FrameRecordStore<Record> store;
//   store.AddFrame();  store.Append(record); ...      // frame 0, then frame 1, ...
//   store.ForEach(frame, [](const Record& r) {...});   // in the order appended

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <stdexcept>
#include <string>
#include <system_error>
#include <type_traits>
#include <vector>

namespace pavemap {

template <typename Record>
class FrameRecordStore {
  static_assert(std::is_trivially_copyable<Record>::value,
                "records are written to the file as bytes");

 public:
  // 1 << 16 records of 20 bytes: 1.25 MiB in memory.
  explicit FrameRecordStore(size_t buffer_records = 1 << 16)
      : buffer_records_(std::max<size_t>(1, buffer_records)) {}
  ~FrameRecordStore() {
    if (fd_ >= 0) ::close(fd_);
  }
  FrameRecordStore(const FrameRecordStore&) = delete;
  FrameRecordStore& operator=(const FrameRecordStore&) = delete;

  // Opens the next frame's (empty) record list; frames are numbered 0, 1, ... in order.
  void AddFrame() { spans_.push_back({total_, 0}); }
  void ReserveFrames(size_t num_frames) { spans_.reserve(num_frames); }
  size_t num_frames() const { return spans_.size(); }
  uint64_t num_records() const { return total_; }
  // Records held in memory (the rest are in the file).
  size_t num_buffered() const { return pending_.size(); }
  bool memory_only() const { return memory_only_; }

  // Appends a record to the newest frame's list (AddFrame first).
  void Append(const Record& record) {
    if (spans_.empty()) throw std::logic_error("FrameRecordStore::Append before AddFrame");
    pending_.push_back(record);
    ++total_;
    ++spans_.back().count;
    if (pending_.size() >= buffer_records_ && !memory_only_) Flush();
  }

  // visit(record) for each record of `frame`, in the order appended. Throws
  // std::runtime_error when the temporary file cannot be read back.
  template <typename Visit>
  void ForEach(size_t frame, Visit&& visit) const {
    const Span& span = spans_.at(frame);
    uint64_t index = span.first;
    const uint64_t end = span.first + span.count;
    if (index < file_records_) {
      std::vector<Record> scratch(std::min(end, file_records_) - index);
      ReadFile(index, &scratch);
      for (const Record& record : scratch) visit(record);
      index += scratch.size();
    }
    for (; index < end; ++index) visit(pending_[index - file_records_]);
  }

 private:
  struct Span {
    uint64_t first = 0;  // index of the frame's first record in the whole sequence
    uint64_t count = 0;
  };

  // Moves the buffered records to the end of the file (created on first use).
  void Flush() {
    if (fd_ < 0 && !Open()) return;
    const char* data = reinterpret_cast<const char*>(pending_.data());
    size_t remaining = pending_.size() * sizeof(Record);
    off_t offset = static_cast<off_t>(file_records_ * sizeof(Record));
    while (remaining > 0) {
      const ssize_t written = ::pwrite(fd_, data, remaining, offset);
      if (written < 0 && errno == EINTR) continue;
      if (written <= 0) {
        // The records already in the file stay valid (file_records_ is not advanced); the
        // rest are kept in memory from now on.
        memory_only_ = true;
        return;
      }
      data += written;
      offset += written;
      remaining -= static_cast<size_t>(written);
    }
    file_records_ += pending_.size();
    pending_.clear();  // keeps its capacity: the buffer is reused
  }

  bool Open() {
    std::error_code error;
    std::filesystem::path dir = std::filesystem::temp_directory_path(error);
    if (error) dir = "/tmp";
    std::string path = (dir / "pavemap_frame_records_XXXXXX").string();
    fd_ = ::mkstemp(path.data());
    if (fd_ < 0) {
      memory_only_ = true;
      return false;
    }
    ::unlink(path.c_str());  // the open descriptor keeps the data until close
    return true;
  }

  void ReadFile(uint64_t first, std::vector<Record>* records) const {
    char* data = reinterpret_cast<char*>(records->data());
    size_t remaining = records->size() * sizeof(Record);
    off_t offset = static_cast<off_t>(first * sizeof(Record));
    while (remaining > 0) {
      const ssize_t got = ::pread(fd_, data, remaining, offset);
      if (got < 0 && errno == EINTR) continue;
      if (got <= 0) {
        throw std::runtime_error(
            std::string("FrameRecordStore: cannot read back the temporary record file: ") +
            (got < 0 ? std::strerror(errno) : "unexpected end of file"));
      }
      data += got;
      offset += got;
      remaining -= static_cast<size_t>(got);
    }
  }

  size_t buffer_records_;
  std::vector<Span> spans_;        // per frame
  std::vector<Record> pending_;    // records file_records_ .. total_ - 1
  uint64_t total_ = 0;
  uint64_t file_records_ = 0;      // records 0 .. file_records_ - 1 are in the file
  int fd_ = -1;
  bool memory_only_ = false;
};

}  // namespace pavemap
