#include "vo/spill_file.h"

#include <fcntl.h>
#include <linux/magic.h>
#include <sys/vfs.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <stdexcept>
#include <string>
#include <system_error>

namespace pavemap {
namespace {

bool IsRamBacked(const struct statfs& info) {
  return info.f_type == TMPFS_MAGIC || info.f_type == RAMFS_MAGIC;
}

}  // namespace

SpillFile::SpillFile(size_t buffer_bytes) : buffer_bytes_(std::max<size_t>(1, buffer_bytes)) {}

SpillFile::~SpillFile() {
  if (fd_ >= 0) ::close(fd_);
}

uint64_t SpillFile::Append(const void* data, size_t size) {
  if (!memory_only_ && !buffer_.empty() && buffer_.size() + size > buffer_bytes_) Flush();
  const uint64_t offset = this->size();
  const char* bytes = static_cast<const char*>(data);
  buffer_.insert(buffer_.end(), bytes, bytes + size);
  return offset;
}

void SpillFile::CheckRange(uint64_t offset, size_t size, const char* what) const {
  if (offset > this->size() || size > this->size() - offset) {
    throw std::logic_error(std::string("SpillFile::") + what + ": bytes " +
                           std::to_string(offset) + " + " + std::to_string(size) +
                           " beyond the " + std::to_string(this->size()) + " written");
  }
}

void SpillFile::WriteAt(uint64_t offset, const void* data, size_t size) {
  CheckRange(offset, size, "WriteAt");
  const char* bytes = static_cast<const char*>(data);
  // The part in the file.
  while (size > 0 && offset < flushed_) {
    const size_t part = static_cast<size_t>(std::min<uint64_t>(size, flushed_ - offset));
    const ssize_t written = ::pwrite(fd_, bytes, part, static_cast<off_t>(offset));
    if (written < 0 && errno == EINTR) continue;
    if (written <= 0) {
      throw std::runtime_error(std::string("SpillFile: cannot rewrite the temporary file: ") +
                               (written < 0 ? std::strerror(errno) : "nothing written"));
    }
    bytes += written;
    offset += static_cast<uint64_t>(written);
    size -= static_cast<size_t>(written);
  }
  // The part still in the buffer.
  if (size > 0) std::memcpy(buffer_.data() + (offset - flushed_), bytes, size);
}

void SpillFile::Read(uint64_t offset, void* data, size_t size) const {
  CheckRange(offset, size, "Read");
  char* bytes = static_cast<char*>(data);
  while (size > 0 && offset < flushed_) {
    const size_t part = static_cast<size_t>(std::min<uint64_t>(size, flushed_ - offset));
    const ssize_t got = ::pread(fd_, bytes, part, static_cast<off_t>(offset));
    if (got < 0 && errno == EINTR) continue;
    if (got <= 0) {
      throw std::runtime_error(std::string("SpillFile: cannot read back the temporary file: ") +
                               (got < 0 ? std::strerror(errno) : "unexpected end of file"));
    }
    bytes += got;
    offset += static_cast<uint64_t>(got);
    size -= static_cast<size_t>(got);
  }
  if (size > 0) std::memcpy(bytes, buffer_.data() + (offset - flushed_), size);
}

void SpillFile::Flush() {
  if (fd_ < 0 && !Open()) return;
  const char* data = buffer_.data();
  size_t remaining = buffer_.size();
  off_t offset = static_cast<off_t>(flushed_);
  while (remaining > 0) {
    const ssize_t written = ::pwrite(fd_, data, remaining, offset);
    if (written < 0 && errno == EINTR) continue;
    if (written <= 0) {
      // What is in the file up to flushed_ stays valid; the buffer keeps the rest.
      memory_only_ = true;
      return;
    }
    data += written;
    offset += written;
    remaining -= static_cast<size_t>(written);
  }
  flushed_ += buffer_.size();
  buffer_.clear();  // keeps its capacity: the buffer is reused
}

bool SpillFile::Open() {
  std::string path = SpillDirectory() + "/pavemap_vo_spill_XXXXXX";
  fd_ = ::mkstemp(path.data());
  if (fd_ < 0) {
    memory_only_ = true;
    return false;
  }
  ::unlink(path.c_str());  // the open descriptor keeps the data until close
  struct statfs info {};
  in_ram_ = ::fstatfs(fd_, &info) == 0 && IsRamBacked(info);
  return true;
}

std::string SpillDirectory() {
  std::error_code error;
  const std::filesystem::path dir = std::filesystem::temp_directory_path(error);
  return error ? std::string("/tmp") : dir.string();
}

bool IsRamBackedDirectory(const std::string& dir) {
  struct statfs info {};
  return ::statfs(dir.c_str(), &info) == 0 && IsRamBacked(info);
}

}  // namespace pavemap
