#include "io/atomic_write.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <nlohmann/json.hpp>
#include <ostream>
#include <stdexcept>

#include "core/error.h"
#include "io/json_file.h"
#include "support/test_support.h"

namespace pavemap {
namespace {
namespace fs = std::filesystem;

using ::testing::HasSubstr;
using testing::ReadTextFile;
using testing::TempDir;

int CountEntries(const std::string& dir) {
  int count = 0;
  for ([[maybe_unused]] const auto& entry : fs::directory_iterator(dir)) ++count;
  return count;
}

TEST(AtomicWriteTest, WritesTheContentsAndLeavesNoTemporaryFile) {
  TempDir dir;
  WriteFileAtomically(dir.File("a.txt"), "hello\n");
  EXPECT_EQ(ReadTextFile(dir.File("a.txt")), "hello\n");
  WriteFileAtomically(dir.File("a.txt"), [](std::ostream& out) { out << "replaced"; });
  EXPECT_EQ(ReadTextFile(dir.File("a.txt")), "replaced");
  EXPECT_EQ(CountEntries(dir.path()), 1);
}

TEST(AtomicWriteTest, TemporaryFileIsHiddenInTheSameDirectoryWithTheSameExtension) {
  TempDir dir;
  AtomicFile file(dir.File("map.ply"));
  EXPECT_EQ(fs::path(file.temp_path()).parent_path(), fs::path(dir.path()));
  EXPECT_EQ(fs::path(file.temp_path()).extension(), ".ply");
  EXPECT_EQ(fs::path(file.temp_path()).filename().string()[0], '.');
  file.stream() << "ply\n";
  EXPECT_TRUE(fs::exists(file.temp_path()));
  EXPECT_FALSE(fs::exists(dir.File("map.ply")));  // nothing at the destination until Commit
  file.Commit();
  EXPECT_FALSE(fs::exists(file.temp_path()));
  EXPECT_EQ(ReadTextFile(dir.File("map.ply")), "ply\n");
}

TEST(AtomicWriteTest, AFailedWriteLeavesTheEarlierFileUntouchedAndNoTemporary) {
  TempDir dir;
  WriteFileAtomically(dir.File("trajectory.tum"), "earlier result\n");
  EXPECT_THROW(WriteFileAtomically(dir.File("trajectory.tum"),
                                   [](std::ostream& out) {
                                     out << "half of a new res";
                                     throw std::runtime_error("killed mid-write");
                                   }),
               std::runtime_error);
  EXPECT_EQ(ReadTextFile(dir.File("trajectory.tum")), "earlier result\n");
  EXPECT_EQ(CountEntries(dir.path()), 1);
}

TEST(AtomicWriteTest, WithoutCommitNothingAppears) {
  TempDir dir;
  {
    AtomicFile file(dir.File("report.json"));
    file.stream() << "{";
  }
  EXPECT_EQ(CountEntries(dir.path()), 0);
}

TEST(AtomicWriteTest, WriterUsingTheTemporaryPathDirectly) {
  // Writers that take a path (cv::imwrite, PCL) write temp_path(), then Commit.
  TempDir dir;
  AtomicFile file(dir.File("image.txt"));
  testing::WriteTextFile(file.temp_path(), "by path");
  file.Commit();
  EXPECT_EQ(ReadTextFile(dir.File("image.txt")), "by path");
  AtomicFile empty(dir.File("never.txt"));
  EXPECT_THROW(empty.Commit(), std::runtime_error);
  EXPECT_FALSE(fs::exists(dir.File("never.txt")));
}

TEST(AtomicWriteTest, UnwritableDirectoryNamesThePath) {
  try {
    WriteFileAtomically("/no/such/dir/out.txt", "x");
    FAIL();
  } catch (const std::runtime_error& error) {
    EXPECT_THAT(error.what(), HasSubstr("/no/such/dir/out.txt: cannot open for writing"));
  }
}

TEST(AtomicWriteTest, CreateDirectoriesMakesParents) {
  TempDir dir;
  CreateDirectories(dir.File("a/b/c"));
  EXPECT_TRUE(fs::is_directory(dir.File("a/b/c")));
  testing::WriteTextFile(dir.File("file"), "x");
  EXPECT_THROW(CreateDirectories(dir.File("file/sub")), std::runtime_error);
}

TEST(JsonFileTest, RoundTripAndErrors) {
  TempDir dir;
  nlohmann::ordered_json j;
  j["b"] = 1;
  j["a"] = {1.5, 2.5};
  WriteJsonFile(dir.File("x.json"), j);
  EXPECT_EQ(ReadTextFile(dir.File("x.json")), "{\n  \"b\": 1,\n  \"a\": [\n    1.5,\n    2.5\n  ]\n}\n");
  EXPECT_EQ(ReadJsonFile(dir.File("x.json"))["a"][1].get<double>(), 2.5);
  testing::WriteTextFile(dir.File("bad.json"), "{\"a\": [1, 2}\n");
  try {
    ReadJsonFile(dir.File("bad.json"));
    FAIL();
  } catch (const InputError& error) {
    EXPECT_THAT(error.what(), HasSubstr(dir.File("bad.json") + ": malformed JSON"));
    EXPECT_THAT(error.what(), HasSubstr("line 1"));
  }
  EXPECT_THROW(ReadJsonFile(dir.File("missing.json")), InputError);
}

TEST(JsonFileTest, WarningsToJson) {
  const nlohmann::ordered_json j =
      InputWarningsToJson({{"gps.csv", 7, "latitude 91 outside [-90, 90]; row skipped"}});
  ASSERT_EQ(j.size(), 1u);
  EXPECT_EQ(j[0]["file"], "gps.csv");
  EXPECT_EQ(j[0]["line"], 7);
  EXPECT_EQ(j[0]["message"], "latitude 91 outside [-90, 90]; row skipped");
}

}  // namespace
}  // namespace pavemap
