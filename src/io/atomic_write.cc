#include "io/atomic_write.h"

#include <fcntl.h>
#include <unistd.h>

#include <atomic>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <stdexcept>

namespace pavemap {
namespace {

std::string MakeTempPath(const std::string& final_path) {
  static std::atomic<unsigned> counter{0};
  const std::filesystem::path path(final_path);
  const std::string unique =
      std::to_string(::getpid()) + "-" + std::to_string(counter.fetch_add(1));
  // ".map.tmp-123-0.ply": hidden, same directory (rename stays atomic), same extension.
  const std::string name = "." + path.stem().string() + ".tmp-" + unique + path.extension().string();
  return (path.parent_path() / name).string();
}

void FsyncPath(const std::string& path) {
  const int fd = ::open(path.c_str(), O_RDONLY);
  if (fd < 0) throw std::runtime_error(path + ": cannot reopen for fsync");
  const int rc = ::fsync(fd);
  ::close(fd);
  if (rc != 0) throw std::runtime_error(path + ": fsync failed");
}

void FsyncDirectoryOf(const std::string& path) {
  std::string dir = std::filesystem::path(path).parent_path().string();
  if (dir.empty()) dir = ".";
  const int fd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY);
  if (fd >= 0) {
    ::fsync(fd);  // best effort: some filesystems refuse fsync on directories
    ::close(fd);
  }
}

}  // namespace

struct AtomicFile::StreamHolder {
  std::ofstream stream;
};

AtomicFile::AtomicFile(std::string final_path)
    : final_path_(std::move(final_path)), temp_path_(MakeTempPath(final_path_)) {}

AtomicFile::~AtomicFile() {
  delete stream_;
  if (!committed_) std::remove(temp_path_.c_str());
}

std::ostream& AtomicFile::stream() {
  if (stream_ == nullptr) {
    stream_ = new StreamHolder;
    stream_->stream.open(temp_path_, std::ios::binary | std::ios::trunc);
    if (!stream_->stream) throw std::runtime_error(final_path_ + ": cannot open for writing");
  }
  return stream_->stream;
}

void AtomicFile::Commit() {
  if (stream_ != nullptr) {
    stream_->stream.flush();
    const bool ok = static_cast<bool>(stream_->stream);
    stream_->stream.close();
    if (!ok) throw std::runtime_error(final_path_ + ": write failed (disk full?)");
  }
  if (!std::filesystem::exists(temp_path_)) {
    throw std::runtime_error(final_path_ + ": nothing was written to the temporary file");
  }
  FsyncPath(temp_path_);
  if (std::rename(temp_path_.c_str(), final_path_.c_str()) != 0) {
    throw std::runtime_error(final_path_ + ": cannot rename the temporary file into place");
  }
  committed_ = true;
  FsyncDirectoryOf(final_path_);
}

void WriteFileAtomically(const std::string& path, const std::string& contents) {
  AtomicFile file(path);
  file.stream() << contents;
  file.Commit();
}

void WriteFileAtomically(const std::string& path,
                         const std::function<void(std::ostream&)>& writer) {
  AtomicFile file(path);
  writer(file.stream());
  file.Commit();
}

void CreateDirectories(const std::string& path) {
  std::error_code error;
  std::filesystem::create_directories(path, error);
  if (error) throw std::runtime_error(path + ": cannot create directory: " + error.message());
}

}  // namespace pavemap
