// The map stage (pipelines/fuse_stage.cc) with 0-4 stereo workers: the keyframes are prepared
// side by side (rig + motion stereo, images from the shared cache) but fused in keyframe
// order, so map.ply and damage.csv must not depend on the number of OpenCV threads.

#include "pipelines/fuse_stage.h"

#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <opencv2/core/utility.hpp>
#include <string>

#include "io/json_file.h"
#include "io/flight_reader.h"
#include "pipelines/pipeline_test_util.h"
#include "pipelines/rig_stereo.h"
#include "support/test_support.h"

namespace pavemap {
namespace {
using testing::ReadTextFile;
using testing::TempDir;

// Restores OpenCV's thread count when a test ends.
class OpenCvThreads {
 public:
  OpenCvThreads() : saved_(cv::getNumThreads()) {}
  ~OpenCvThreads() { cv::setNumThreads(saved_); }

 private:
  int saved_;
};

FuseOptions Options(const std::string& flight, const std::string& out) {
  FuseOptions options;
  options.output_dir = out;
  options.flight_dir = flight;
  // Ground-truth poses: the fusion alone, no VO run needed.
  options.poses_path = flight + "/groundtruth/poses.tum";
  options.poses_frame = PosesFrame::kEnu;
  options.keyframe_spacing_m = 0.15;
  // Small tiles retired early: the tile worker runs many times during the flight.
  options.config.mapping.fusion.tile_size_m = 2.0;
  options.config.mapping.fusion.tile_retire_keyframes = 2;
  options.config.mapping.surface.window_size_m = 1.0;
  options.config.mapping.surface.smoothing_radius_m = 0.05;
  options.config.motion_stereo.min_rig_sigma_m = 0.0;  // motion stereo at every keyframe
  return options;
}

TEST(FuseStage, MapIsByteIdenticalWhateverTheNumberOfStereoWorkers) {
  const OpenCvThreads restore;
  const std::string flight = testing::SyntheticTestFlight(11, 1.5);
  std::string map_ply, damage_csv;
  for (int threads : {1, 2, 3, 4}) {
    SCOPED_TRACE("OpenCV threads " + std::to_string(threads));
    cv::setNumThreads(threads);
    TempDir out;
    const FuseSummary summary = RunFuse(Options(flight, out.path()));
    EXPECT_GE(summary.num_keyframes, 8);
    EXPECT_GT(summary.num_points, 1000);
    const nlohmann::json report = ReadJsonFile(out.File("fuse_report.json"));
    // Most keyframes were matched with a partner keyframe: the cache served partners.
    EXPECT_GE(report["motion_stereo"]["keyframes"].get<int>(), summary.num_keyframes / 2);
    EXPECT_GE(report["fusion"]["tiles_finished"].get<int>(), 4);
    // The detector's account: its candidates are the map's, and its per-tile decisions are
    // those of a whole-map detector (nothing reached beyond a tile or a released block).
    const nlohmann::json& damage = report["damage"];
    EXPECT_EQ(damage["candidates"].get<int>(), summary.num_damage_candidates);
    EXPECT_EQ(damage["regions"].get<int>(),
              damage["candidates"].get<int>() + damage["rejected_small"].get<int>() +
                  damage["rejected_border"].get<int>() + damage["rejected_noise"].get<int>());
    EXPECT_EQ(damage["points_beyond_tile"].get<long>(), 0);
    EXPECT_EQ(damage["far_noise_regions"].get<int>(), 0);
    if (threads == 1) {
      map_ply = ReadTextFile(out.File("map.ply"));
      damage_csv = ReadTextFile(out.File("damage.csv"));
      ASSERT_FALSE(map_ply.empty());
    } else {
      EXPECT_TRUE(ReadTextFile(out.File("map.ply")) == map_ply) << "map.ply differs";
      EXPECT_EQ(ReadTextFile(out.File("damage.csv")), damage_csv);
    }
  }
}

TEST(FuseStage, AnUnreadableKeyframeIsSkippedWithAnyNumberOfWorkers) {
  const OpenCvThreads restore;
  const std::string cached = testing::SyntheticTestFlight(11, 1.5);
  TempDir flight;
  testing::CopyTree(cached, flight.path() + "/f");
  const std::string dir = flight.path() + "/f";
  // Corrupt one left image in the middle of the flight: the reader skips it (policy skip),
  // the keyframe there is not fused, the others are, identically for any thread count.
  std::string frames_csv = ReadTextFile(dir + "/frames.csv");
  size_t line_start = 0;
  for (int line = 0; line < 20; ++line) line_start = frames_csv.find('\n', line_start) + 1;
  const size_t comma = frames_csv.find(',', line_start);
  const size_t end = frames_csv.find_first_of(",\n", comma + 1);
  const std::string left = frames_csv.substr(comma + 1, end - comma - 1);
  {
    std::filesystem::remove(dir + "/" + left);  // a copy, never the cached flight's file
    std::FILE* file = std::fopen((dir + "/" + left).c_str(), "wb");
    ASSERT_NE(file, nullptr) << dir + "/" + left;
    std::fputs("not a png", file);
    std::fclose(file);
  }
  std::string map_ply;
  int keyframes = -1;
  for (int threads : {1, 3}) {
    SCOPED_TRACE("OpenCV threads " + std::to_string(threads));
    cv::setNumThreads(threads);
    TempDir out;
    FuseOptions options = Options(dir, out.path());
    options.keyframe_spacing_m = 1e-6;  // every frame a keyframe, so the bad one is one
    options.max_keyframes = 30;
    const FuseSummary summary = RunFuse(options);
    if (threads == 1) {
      keyframes = summary.num_keyframes;
      map_ply = ReadTextFile(out.File("map.ply"));
      EXPECT_EQ(keyframes, 29);  // 30 keyframes, the unreadable one skipped
    } else {
      EXPECT_EQ(summary.num_keyframes, keyframes);
      EXPECT_TRUE(ReadTextFile(out.File("map.ply")) == map_ply) << "map.ply differs";
    }
  }
}

// reconstruct computes the rig stereo of the first keyframes during the BA; the map stage
// reads those back and matches the others itself. The map must be the one it makes alone.
TEST(FuseStage, PrefetchedRigStereoGivesTheSameMap) {
  const OpenCvThreads restore;
  cv::setNumThreads(2);
  const std::string flight = testing::SyntheticTestFlight(11, 1.5);
  TempDir alone;
  const FuseSummary reference = RunFuse(Options(flight, alone.path()));
  EXPECT_EQ(reference.rig_prefetched_keyframes, 0);

  // Every second frame of the flight, so some keyframes are prefetched and some are not.
  const int num_frames = FlightReader(flight, FlightReaderOptions()).num_frames();
  std::vector<int> frames;
  for (int i = 0; i < num_frames; i += 2) frames.push_back(i);
  RigStereoPrefetch prefetch(flight, PipelineConfig(), /*max_bytes=*/1ull << 40);
  for (int frame : frames) prefetch.Add(frame);
  prefetch.Wait();
  EXPECT_EQ(prefetch.num_prefetched(), static_cast<int>(frames.size()));
  RigStereo rig;
  EXPECT_FALSE(prefetch.Get(1, &rig)) << "frame 1 was not prefetched";
  ASSERT_TRUE(prefetch.Get(0, &rig));
  EXPECT_TRUE(rig.ok);
  EXPECT_EQ(rig.depth_m.type(), CV_32F);
  EXPECT_GT(cv::countNonZero(rig.depth_m > 0), rig.depth_m.total() / 2);

  TempDir with_prefetch;
  FuseOptions options = Options(flight, with_prefetch.path());
  options.prefetched_rig_stereo = &prefetch;
  const FuseSummary summary = RunFuse(options);
  EXPECT_EQ(summary.num_keyframes, reference.num_keyframes);
  EXPECT_GT(summary.rig_prefetched_keyframes, 0);
  EXPECT_LT(summary.rig_prefetched_keyframes, summary.num_keyframes);
  EXPECT_TRUE(ReadTextFile(with_prefetch.File("map.ply")) == ReadTextFile(alone.File("map.ply")))
      << "map.ply differs";
  EXPECT_EQ(ReadTextFile(with_prefetch.File("damage.csv")), ReadTextFile(alone.File("damage.csv")));
}

// On disk the prefetch may fill its bound; when its results take memory (no file, or a file
// in a tmpfs $TMPDIR) it keeps to 64 MiB, or to a smaller bound.
TEST(FuseStage, RigStereoPrefetchBudgetIsSmallWhenItsResultsTakeMemory) {
  EXPECT_EQ(RigStereoPrefetchBudget(false, 1ull << 30), 1ull << 30);
  EXPECT_EQ(RigStereoPrefetchBudget(true, 1ull << 30), 64ull << 20);
  EXPECT_EQ(RigStereoPrefetchBudget(true, 1000), 1000u);
}

TEST(FuseStage, RigStereoPrefetchDoesWhatIsAddedUntilItsBudgetOrStop) {
  const std::string flight = testing::SyntheticTestFlight(11, 1.5);
  {
    // One result is more than a 1-byte budget: the prefetch ends after the first keyframe.
    RigStereoPrefetch prefetch(flight, PipelineConfig(), /*max_bytes=*/1);
    for (int frame : {3, 4, 5}) prefetch.Add(frame);
    prefetch.Wait();
    EXPECT_EQ(prefetch.num_prefetched(), 1);
    RigStereo rig;
    EXPECT_TRUE(prefetch.Get(3, &rig));
    EXPECT_FALSE(prefetch.Get(4, &rig));
    EXPECT_GT(rig.ms, 0.0);
    EXPECT_GT(prefetch.prefetch_ms(), 0.0);
  }
  {
    // Keyframes added over time, as the VO makes them, are all done.
    RigStereoPrefetch prefetch(flight, PipelineConfig(), 1ull << 40);
    prefetch.Add(0);
    prefetch.Wait();
    EXPECT_EQ(prefetch.num_prefetched(), 1);
    prefetch.Add(2);
    prefetch.Add(4);
    prefetch.Wait();
    EXPECT_EQ(prefetch.num_prefetched(), 3);
  }
  {
    // Stopped at once: at most the keyframe in progress is done; stopping again is harmless.
    RigStereoPrefetch prefetch(flight, PipelineConfig(), 1ull << 40);
    for (int frame = 0; frame < 8; ++frame) prefetch.Add(frame);
    prefetch.Stop();
    prefetch.Stop();
    EXPECT_LE(prefetch.num_prefetched(), 1);
    prefetch.Add(8);  // after Stop: ignored
    prefetch.Wait();
    EXPECT_LE(prefetch.num_prefetched(), 1);
  }
  {
    // A frame index beyond the flight ends the prefetch there, without an error.
    RigStereoPrefetch prefetch(flight, PipelineConfig(), 1ull << 40);
    for (int frame : {0, 1 << 20, 1}) prefetch.Add(frame);
    prefetch.Wait();
    EXPECT_EQ(prefetch.num_prefetched(), 1);
    RigStereo rig;
    EXPECT_FALSE(prefetch.Get(1, &rig));
  }
}

}  // namespace
}  // namespace pavemap
