#pragma once

#include <string>

namespace pavemap {
namespace testing {

// A fresh, empty directory under the system temp dir, removed by the destructor.
class TempDir {
 public:
  TempDir();
  ~TempDir();
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  const std::string& path() const { return path_; }
  // path() + "/" + name
  std::string File(const std::string& name) const;

 private:
  std::string path_;
};

// Sets an environment variable for one scope, then restores it (or unsets it again).
class ScopedEnv {
 public:
  ScopedEnv(std::string name, const std::string& value);
  ~ScopedEnv();
  ScopedEnv(const ScopedEnv&) = delete;
  ScopedEnv& operator=(const ScopedEnv&) = delete;

 private:
  std::string name_;
  std::string old_value_;
  bool had_value_ = false;
};

// ../shared/data relative to the project root (tests run there), or PAVEMAP_SHARED_DATA.
// Empty when absent: callers GTEST_SKIP() with a message.
std::string SharedDataDir();

// The pavemap binary under test (set by ctest through PAVEMAP_BINARY).
std::string PavemapBinary();

// Runs a shell command, returns its exit code, stores stdout+stderr in *output.
int RunCommand(const std::string& command, std::string* output);

// Writes a text file (parents created).
void WriteTextFile(const std::string& path, const std::string& contents);
std::string ReadTextFile(const std::string& path);

}  // namespace testing
}  // namespace pavemap

#define PAVEMAP_SKIP_WITHOUT_SHARED_DATA(subdir)                                          \
  do {                                                                                     \
    if (::pavemap::testing::SharedDataDir().empty() ||                                     \
        !std::filesystem::exists(::pavemap::testing::SharedDataDir() + "/" + (subdir))) {  \
      GTEST_SKIP() << "../shared/data/" << (subdir) << " is absent; skipping";             \
    }                                                                                      \
  } while (0)
