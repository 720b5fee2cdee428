#include "pipelines/stage_cache.h"

#include <gtest/gtest.h>

#include <chrono>
#include <filesystem>
#include <nlohmann/json.hpp>

#include "core/error.h"
#include "support/test_support.h"

namespace pavemap {
namespace {
namespace fs = std::filesystem;
using testing::TempDir;
using testing::WriteTextFile;

TEST(HasherTest, DeterministicAndSensitiveToBoundaries) {
  EXPECT_EQ(Hasher().Add("abc").Hex(), Hasher().Add("abc").Hex());
  EXPECT_NE(Hasher().Add("abc").Hex(), Hasher().Add("abd").Hex());
  // The length prefix keeps ("ab", "c") apart from ("a", "bc").
  EXPECT_NE(Hasher().Add("ab").Add("c").Hex(), Hasher().Add("a").Add("bc").Hex());
  EXPECT_EQ(Hasher().Add("").Hex().size(), 16u);
  // FNV-1a 64 of the empty byte string is its offset basis.
  EXPECT_EQ(Hasher().Hex(), "cbf29ce484222325");
}

TEST(FingerprintTest, SeesContentAddedFilesAndLargeFileTimes) {
  TempDir dir;
  WriteTextFile(dir.File("flight/calibration.json"), "{\"fx\": 1}");
  WriteTextFile(dir.File("flight/left/000000.png"), std::string(100, 'x'));
  const std::string flight = dir.File("flight");
  const std::string base = FingerprintDirectory(flight, 50);
  EXPECT_EQ(FingerprintDirectory(flight, 50), base);

  WriteTextFile(dir.File("flight/calibration.json"), "{\"fx\": 2}");
  const std::string edited = FingerprintDirectory(flight, 50);
  EXPECT_NE(edited, base);

  WriteTextFile(dir.File("flight/gps.csv"), "timestamp_s\n");
  const std::string added = FingerprintDirectory(flight, 50);
  EXPECT_NE(added, edited);

  // Above the content limit only size and modification time count.
  fs::last_write_time(dir.File("flight/left/000000.png"),
                      fs::last_write_time(dir.File("flight/left/000000.png")) +
                          std::chrono::seconds(10));
  EXPECT_NE(FingerprintDirectory(flight, 50), added);

  EXPECT_THROW(FingerprintDirectory(dir.File("missing")), InputError);
}

TEST(FingerprintTest, ImagesCountByTimeWhateverTheirSize) {
  TempDir dir;
  const std::string image = dir.File("flight/left/000000.png");
  WriteTextFile(image, std::string(100, 'x'));
  const std::string flight = dir.File("flight");
  const auto time = fs::last_write_time(image);
  const std::string base = FingerprintDirectory(flight, 1 << 20);
  // Same size and time, other content: not read (an image below the limit is not hashed).
  WriteTextFile(image, std::string(100, 'y'));
  fs::last_write_time(image, time);
  EXPECT_EQ(FingerprintDirectory(flight, 1 << 20), base);
  // A new time (any edit) is seen.
  fs::last_write_time(image, time + std::chrono::seconds(10));
  EXPECT_NE(FingerprintDirectory(flight, 1 << 20), base);
}

TEST(StageTest, NamesRoundTrip) {
  for (Stage stage : AllStages()) EXPECT_EQ(ParseStage(ToString(stage), "test"), stage);
  try {
    ParseStage("fusion", "--from");
    FAIL() << "expected InputError";
  } catch (const InputError& error) {
    EXPECT_NE(std::string(error.what()).find("--from"), std::string::npos);
    EXPECT_NE(std::string(error.what()).find("vo, ba, eval, map, plots"),
              std::string::npos);
  }
}

TEST(StageCacheTest, KeyDependsOnEveryPart) {
  const nlohmann::ordered_json options = {{"a", 1}};
  const std::string key = StageCache::MakeKey(Stage::kVo, "f", options, {"u"});
  EXPECT_EQ(StageCache::MakeKey(Stage::kVo, "f", options, {"u"}), key);
  EXPECT_NE(StageCache::MakeKey(Stage::kBa, "f", options, {"u"}), key);
  EXPECT_NE(StageCache::MakeKey(Stage::kVo, "g", options, {"u"}), key);
  EXPECT_NE(StageCache::MakeKey(Stage::kVo, "f", {{"a", 2}}, {"u"}), key);
  EXPECT_NE(StageCache::MakeKey(Stage::kVo, "f", options, {"v"}), key);
  EXPECT_NE(StageCache::MakeKey(Stage::kVo, "f", options, {}), key);
}

TEST(StageCacheTest, FreshOnlyWithSameKeyAndAllOutputs) {
  TempDir dir;
  const StageCache cache(dir.path(), StageCachePolicy{});
  EXPECT_FALSE(cache.IsFresh(Stage::kVo, "k1"));
  WriteTextFile(dir.File("trajectory.tum"), "0 0 0 0 0 0 0 1\n");
  cache.Record(Stage::kVo, "k1", {"trajectory.tum"}, {{"frames", 3}, {"keyframes", 1}});
  EXPECT_TRUE(cache.IsFresh(Stage::kVo, "k1"));
  EXPECT_FALSE(cache.IsFresh(Stage::kVo, "k2"));
  EXPECT_FALSE(cache.IsFresh(Stage::kBa, "k1"));
  const nlohmann::ordered_json summary = cache.Summary(Stage::kVo);
  EXPECT_EQ(summary["frames"], 3);
  EXPECT_EQ(summary.begin().key(), "frames");  // the stage's own key order is kept

  fs::remove(dir.File("trajectory.tum"));
  EXPECT_FALSE(cache.IsFresh(Stage::kVo, "k1"));
  WriteTextFile(dir.File("trajectory.tum"), "0 0 0 0 0 0 0 1\n");
  EXPECT_TRUE(cache.IsFresh(Stage::kVo, "k1"));

  cache.Invalidate(Stage::kVo);
  EXPECT_FALSE(cache.IsFresh(Stage::kVo, "k1"));

  // A corrupt record only costs a rerun.
  cache.Record(Stage::kVo, "k1", {"trajectory.tum"}, {});
  WriteTextFile(cache.RecordPath(Stage::kVo), "{\"key\": ");
  EXPECT_FALSE(cache.IsFresh(Stage::kVo, "k1"));
}

TEST(StageCacheTest, ForceAndFromOverrideFreshness) {
  TempDir dir;
  const StageCache cache(dir.path(), StageCachePolicy{});
  for (Stage stage : AllStages()) cache.Record(stage, "k", {}, {});
  for (Stage stage : AllStages()) EXPECT_TRUE(cache.IsFresh(stage, "k"));

  StageCachePolicy force;
  force.force = true;
  for (Stage stage : AllStages()) EXPECT_FALSE(StageCache(dir.path(), force).IsFresh(stage, "k"));

  StageCachePolicy from;
  from.has_from = true;
  from.from = Stage::kBa;
  const StageCache from_ba(dir.path(), from);
  EXPECT_TRUE(from_ba.IsFresh(Stage::kVo, "k"));
  EXPECT_FALSE(from_ba.IsFresh(Stage::kBa, "k"));
  EXPECT_FALSE(from_ba.IsFresh(Stage::kEval, "k"));
  EXPECT_FALSE(from_ba.IsFresh(Stage::kMap, "k"));
  EXPECT_FALSE(from_ba.IsFresh(Stage::kPlots, "k"));
}

}  // namespace
}  // namespace pavemap
