#pragma once

// A scratch file for data that a long computation must keep but rarely reads again: the VO's
// keyframes and landmarks that tracking and local mapping no longer touch (only map.bin's
// export at the end reads them, or a return to the same road). Records are appended through a
// write buffer and can be read back or overwritten in place by offset. The file is unlinked as
// soon as it is created (in std::filesystem::temp_directory_path(), i.e. $TMPDIR), so it
// disappears with the object or the process, also on a crash. If it cannot be created or
// written, the data stays in memory (memory_only() says so) and every read returns the same
// bytes, so results never depend on it.
//
//   SpillFile file;
//   const uint64_t offset = file.Append(&record, sizeof(record));
//   file.Read(offset, &copy, sizeof(copy));
//   file.WriteAt(offset, &changed, sizeof(changed));

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

namespace pavemap {

class SpillFile {
 public:
  // Appended bytes are written to the file in pieces of about `buffer_bytes`.
  explicit SpillFile(size_t buffer_bytes = 1 << 20);
  ~SpillFile();
  SpillFile(const SpillFile&) = delete;
  SpillFile& operator=(const SpillFile&) = delete;

  // Appends `size` bytes; returns the offset of the first.
  uint64_t Append(const void* data, size_t size);
  // Overwrites bytes appended earlier: [offset, offset + size) must lie below size().
  // Throws std::logic_error otherwise, std::runtime_error when the file cannot be written.
  void WriteAt(uint64_t offset, const void* data, size_t size);
  // Copies bytes appended earlier. Throws std::logic_error when the range is not below
  // size(), std::runtime_error when the file cannot be read back.
  void Read(uint64_t offset, void* data, size_t size) const;

  uint64_t size() const { return flushed_ + buffer_.size(); }
  // Bytes held in memory (the write buffer, or everything when memory_only()).
  size_t buffered_bytes() const { return buffer_.size(); }
  bool memory_only() const { return memory_only_; }
  // The file lies on a RAM-backed file system (tmpfs, ramfs: a $TMPDIR of /tmp on tmpfs, as
  // many distributions mount it): its bytes take memory as if they were kept, though not in
  // this process's RSS. False before the file exists (the first flush creates it).
  bool in_ram() const { return in_ram_; }

 private:
  // Moves the buffer to the end of the file (created on first use); on failure the file's
  // part stays valid and everything from then on is kept in memory.
  void Flush();
  bool Open();
  void CheckRange(uint64_t offset, size_t size, const char* what) const;

  size_t buffer_bytes_;
  std::vector<char> buffer_;  // bytes [flushed_, size())
  uint64_t flushed_ = 0;      // bytes [0, flushed_) are in the file
  int fd_ = -1;
  bool memory_only_ = false;
  bool in_ram_ = false;
};

// The directory spill files are created in: std::filesystem::temp_directory_path() ($TMPDIR),
// /tmp if that fails.
std::string SpillDirectory();
// Whether `dir` lies on a RAM-backed file system (tmpfs or ramfs); false if it cannot be told.
bool IsRamBackedDirectory(const std::string& dir);

}  // namespace pavemap
