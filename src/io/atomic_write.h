#pragma once

#include <functional>
#include <iosfwd>
#include <string>

namespace pavemap {

// Every output file goes through here: it is written under a temporary name in the same
// directory, flushed to disk (fsync) and renamed over the destination, so a killed run never
// leaves a truncated file and never clobbers an earlier result with a partial one.
//
//   AtomicFile file("out/map.ply");
//   WriteSomething(file.temp_path());   // or file.stream() << ...
//   file.Commit();                      // without Commit, the destructor removes the temp file
class AtomicFile {
 public:
  explicit AtomicFile(std::string final_path);
  ~AtomicFile();
  AtomicFile(const AtomicFile&) = delete;
  AtomicFile& operator=(const AtomicFile&) = delete;

  // The temporary path keeps the destination's extension, so writers that pick the format by
  // extension (cv::imwrite) work on it.
  const std::string& temp_path() const { return temp_path_; }
  const std::string& final_path() const { return final_path_; }
  // A binary stream on the temporary file, opened on first use.
  std::ostream& stream();
  // fsync + rename. Throws std::runtime_error (naming the path) when the write failed.
  void Commit();

 private:
  std::string final_path_;
  std::string temp_path_;
  struct StreamHolder;
  StreamHolder* stream_ = nullptr;
  bool committed_ = false;
};

// Writes `contents` to `path` atomically.
void WriteFileAtomically(const std::string& path, const std::string& contents);
// Calls `writer` on a stream to the temporary file, then commits.
void WriteFileAtomically(const std::string& path, const std::function<void(std::ostream&)>& writer);

// Creates the directory and its parents; throws naming the path on failure.
void CreateDirectories(const std::string& path);

}  // namespace pavemap
