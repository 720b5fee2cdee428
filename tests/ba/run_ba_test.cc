#include "ba/run_ba.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <filesystem>
#include <map>
#include <string>
#include <nlohmann/json.hpp>

#include "ba/sparse_map_io.h"
#include "core/error.h"
#include "io/json_file.h"
#include "io/trajectory_io.h"
#include "support/test_support.h"
#include "synthetic_ba_world.h"

namespace pavemap {
namespace {

using ::testing::HasSubstr;

SparseMap SmallWorldMap(testing::SyntheticBaWorld* world_out = nullptr) {
  testing::SyntheticBaWorldOptions options;
  options.num_keyframes = 8;
  options.frames_between_keyframes = 1;
  testing::SyntheticBaWorld world = testing::MakeSyntheticBaWorld(options);
  if (world_out != nullptr) *world_out = world;
  return world.map;
}

TEST(RunBa, WritesOptimisedMapTrajectoriesAndReport) {
  testing::TempDir dir;
  testing::SyntheticBaWorld world;
  const SparseMap input = SmallWorldMap(&world);
  WriteSparseMap(dir.File(kSparseMapFileName), input);

  BaRunOptions options;
  options.directory = dir.path();
  options.verbose = false;
  const BaSummary summary = RunBa(options);
  EXPECT_TRUE(summary.IsSolutionUsable());
  EXPECT_EQ(summary.num_keyframes, 8);
  EXPECT_EQ(summary.num_frames_refined, 7);

  const SparseMap output = ReadSparseMap(dir.File(kOptimisedSparseMapFileName));
  ASSERT_EQ(output.frames.size(), input.frames.size());
  const std::vector<StampedPose> keyframes = ReadTumTrajectory(dir.File("keyframes.tum"));
  const std::vector<StampedPose> trajectory = ReadTumTrajectory(dir.File("trajectory.tum"));
  const std::vector<StampedPose> vo_trajectory = ReadTumTrajectory(dir.File("trajectory_vo.tum"));
  EXPECT_EQ(keyframes.size(), 8u);
  EXPECT_EQ(trajectory.size(), 15u);
  EXPECT_EQ(ReadTumTrajectory(dir.File("keyframes_vo.tum")).size(), 8u);
  ASSERT_EQ(vo_trajectory.size(), 15u);
  // The TUM poses are world_from_cam of the optimised map, closer to the truth than the VO's.
  double error_ba = 0.0;
  double error_vo = 0.0;
  for (size_t i = 0; i < trajectory.size(); ++i) {
    const Eigen::Vector3d truth = world.truth.frames[i].cam_from_world.Inverse().translation;
    EXPECT_NEAR((trajectory[i].pose.translation -
                 output.frames[i].cam_from_world.Inverse().translation).norm(), 0.0, 1e-9);
    error_ba += (trajectory[i].pose.translation - truth).norm();
    error_vo += (vo_trajectory[i].pose.translation - truth).norm();
  }
  EXPECT_LT(error_ba, 0.5 * error_vo);

  const nlohmann::json report = ReadJsonFile(dir.File("ba_report.json"));
  EXPECT_EQ(report["summary"]["keyframes"].get<int>(), 8);
  EXPECT_EQ(report["options"]["normal_weight"].get<double>(), BaOptions{}.normal_weight);

  // Rerunnable: it reads map.bin, never its own map_ba.bin, so a second run is identical.
  RunBa(options);
  const SparseMap again = ReadSparseMap(dir.File(kOptimisedSparseMapFileName));
  for (size_t i = 0; i < again.frames.size(); ++i) {
    EXPECT_EQ(again.frames[i].cam_from_world.translation, output.frames[i].cam_from_world.translation);
  }
}

// 40 keyframes with a non-keyframe between each two (so the streamed path runs), over a
// plane; `bend_deg` > 0 bends the measured road normal along the flight by ±bend_deg.
SparseMap NormalTestWorldMap(double bend_deg) {
  testing::SyntheticBaWorldOptions options;
  options.num_keyframes = 40;
  options.frames_between_keyframes = 1;
  SparseMap map = testing::MakeSyntheticBaWorld(options).map;
  if (bend_deg > 0.0) testing::BendRoadNormals(bend_deg, &map);
  return map;
}

BaSummary RunBaOn(const SparseMap& map, const testing::TempDir& dir, const BaOptions& ba) {
  WriteSparseMap(dir.File(kSparseMapFileName), map);
  BaRunOptions options;
  options.directory = dir.path();
  options.ba = ba;
  options.verbose = false;
  return RunBa(options);
}

bool SameOptimisedMap(const testing::TempDir& a, const testing::TempDir& b) {
  return testing::ReadTextFile(a.File(kOptimisedSparseMapFileName)) ==
         testing::ReadTextFile(b.File(kOptimisedSparseMapFileName));
}

TEST(RunBa, NormalTestLeavesTheFactorOutWhereTheRoadBends) {
  const SparseMap bent = NormalTestWorldMap(1.0);
  testing::TempDir tested_dir;
  const BaSummary tested = RunBaOn(bent, tested_dir, BaOptions{});
  EXPECT_TRUE(tested.normal_test_ran);
  ASSERT_TRUE(tested.normal_test.valid);
  EXPECT_GT(tested.normal_test.chi2_per_dof, BaOptions{}.normal_test_max_chi2_per_dof);
  EXPECT_FALSE(tested.normal_factor_used);
  EXPECT_EQ(tested.num_normal_residuals, 0);
  // The result is the image-only BA's, to the byte.
  BaOptions image_only;
  image_only.normal_weight = 0.0;
  testing::TempDir plain_dir;
  EXPECT_FALSE(RunBaOn(bent, plain_dir, image_only).normal_factor_used);
  EXPECT_TRUE(SameOptimisedMap(tested_dir, plain_dir));
  EXPECT_EQ(testing::ReadTextFile(tested_dir.File("trajectory.tum")),
            testing::ReadTextFile(plain_dir.File("trajectory.tum")));
  const nlohmann::json report = ReadJsonFile(tested_dir.File("ba_report.json"));
  EXPECT_FALSE(report["summary"]["normal_factor_used"].get<bool>());
  EXPECT_GT(report["summary"]["normal_test"]["chi2_per_dof"].get<double>(), 3.0);
}

TEST(RunBa, NormalTestKeepsTheFactorOnAPlane) {
  const SparseMap plane = NormalTestWorldMap(0.0);
  testing::TempDir tested_dir;
  const BaSummary tested = RunBaOn(plane, tested_dir, BaOptions{});
  EXPECT_TRUE(tested.normal_test_ran);
  EXPECT_LT(tested.normal_test.chi2_per_dof, BaOptions{}.normal_test_max_chi2_per_dof);
  EXPECT_TRUE(tested.normal_factor_used);
  EXPECT_EQ(tested.num_normal_residuals, 40);
  // The same BA as without the test (both start from the input map).
  BaOptions untested;
  untested.normal_test = false;
  testing::TempDir untested_dir;
  const BaSummary direct = RunBaOn(plane, untested_dir, untested);
  EXPECT_FALSE(direct.normal_test_ran);
  EXPECT_TRUE(direct.normal_factor_used);
  EXPECT_TRUE(SameOptimisedMap(tested_dir, untested_dir));
  EXPECT_GT(tested.total_time_s, tested.normal_test_time_s);
}

TEST(RunBa, MissingOrCorruptMapIsAnInputErrorNamingIt) {
  testing::TempDir dir;
  BaRunOptions options;
  options.directory = dir.path();
  options.verbose = false;
  try {
    RunBa(options);
    ADD_FAILURE() << "ran without a map";
  } catch (const InputError& error) {
    EXPECT_THAT(error.what(), HasSubstr("map.bin"));
  }
  testing::WriteTextFile(dir.File("map.bin"), "not a map at all, but long enough to be read");
  EXPECT_THROW(RunBa(options), InputError);
}

TEST(BaCommand, RunsFromTheCliWithConfigOverrides) {
  const std::string binary = testing::PavemapBinary();
  if (binary.empty() || !std::filesystem::exists(binary)) GTEST_SKIP() << "pavemap binary not built";
  testing::TempDir dir;
  WriteSparseMap(dir.File(kSparseMapFileName), SmallWorldMap());
  std::string output;
  EXPECT_EQ(testing::RunCommand(binary + " ba " + dir.path() +
                                    " --set ba.normal_weight=0 --threads 2",
                                &output),
            0)
      << output;
  const nlohmann::json report = ReadJsonFile(dir.File("ba_report.json"));
  EXPECT_EQ(report["options"]["normal_weight"].get<double>(), 0.0);
  EXPECT_EQ(report["options"]["num_threads"].get<int>(), 2);
  EXPECT_EQ(report["summary"]["residuals"]["ground_normal"].get<int>(), 0);
  // A misspelt key is a configuration error (exit code 1) that names it.
  EXPECT_EQ(testing::RunCommand(binary + " ba " + dir.path() + " --set ba.normal_wieght=1",
                                &output),
            1);
  EXPECT_THAT(output, HasSubstr("normal_wieght"));
}


TEST(RunBa, StreamedMapIsByteIdenticalToTheInMemorySolve) {
  // In frame order (as the VO writes map.bin) RunBa holds only the keyframes' observations and
  // streams the rest; out of order it reads the whole map. Both write what the in-memory
  // Solve + WriteSparseMap would.
  for (const bool in_frame_order : {true, false}) {
    testing::TempDir dir;
    SparseMap input = SmallWorldMap();
    std::stable_sort(input.observations.begin(), input.observations.end(),
                     [&](const StereoObservation& a, const StereoObservation& b) {
                       return in_frame_order ? a.frame_id < b.frame_id : a.frame_id > b.frame_id;
                     });
    // Some wrong matches, so that observations are rejected in keyframes and other frames.
    for (size_t i = 0; i < input.observations.size(); i += 13) {
      input.observations[i].measurement += Eigen::Vector3d(30.0, 20.0, 30.0);
    }
    WriteSparseMap(dir.File(kSparseMapFileName), input);
    BaRunOptions options;
    options.directory = dir.path();
    options.verbose = false;
    const BaSummary summary = RunBa(options);
    EXPECT_GT(summary.num_outliers_removed, 0);
    EXPECT_GT(summary.num_frame_outliers_removed, 0);

    SparseMap expected = input;
    BundleAdjuster(options.ba).Solve(BaProblemConfig::AllKeyframes(expected), &expected);
    EXPECT_TRUE(testing::ReadTextFile(dir.File(kOptimisedSparseMapFileName)) ==
                SerializeSparseMap(expected))
        << (in_frame_order ? "streamed" : "whole-map fallback");
  }
}


// The VO without the normal factor measures only the keyframes' grounds (RunVo). The BA
// measures the others when its factor is used, beside the keyframe solves, and the result is
// then that of a map with every ground measured; when the factor is left out it measures
// nothing.
TEST(RunBa, MeasuresTheGroundsTheVoLeftUnmeasuredOnlyForTheFactor) {
  for (const double bend_deg : {0.0, 1.0}) {
    SparseMap measured = NormalTestWorldMap(bend_deg);
    for (MapFrame& frame : measured.frames) frame.ground.normal_in_cam.normalize();  // as stored
    std::map<int, FrameGroundNormal> truth;  // by frame index
    SparseMap unmeasured = measured;
    int num_unmeasured = 0;
    for (MapFrame& frame : unmeasured.frames) {
      if (frame.is_keyframe) continue;
      truth[frame.frame_index] = frame.ground;
      frame.ground = FrameGroundNormal();
      frame.ground.measured = false;
      ++num_unmeasured;
    }
    ASSERT_GT(num_unmeasured, 30);

    testing::TempDir all_dir, measuring_dir, without_dir;
    const BaSummary all = RunBaOn(measured, all_dir, BaOptions{});
    EXPECT_EQ(all.normal_factor_used, bend_deg == 0.0);
    EXPECT_EQ(all.num_grounds_measured, 0);

    WriteSparseMap(measuring_dir.File(kSparseMapFileName), unmeasured);
    BaRunOptions options;
    options.directory = measuring_dir.path();
    options.ba.num_threads = 3;  // two background threads and the caller
    options.verbose = false;
    std::atomic<int> calls{0};
    options.measure_ground = [&](int frame_index) {
      ++calls;
      return truth.at(frame_index);
    };
    const BaSummary summary = RunBa(options);
    const std::string label = bend_deg == 0.0 ? "plane" : "bent road";
    if (bend_deg == 0.0) {
      EXPECT_EQ(calls.load(), num_unmeasured) << label;
      EXPECT_EQ(summary.num_grounds_measured, num_unmeasured) << label;
      // Measured grounds are kept in map_ba.bin.
      const SparseMap output = ReadSparseMap(measuring_dir.File(kOptimisedSparseMapFileName));
      for (const MapFrame& frame : output.frames) EXPECT_TRUE(frame.ground.measured);
    } else {
      EXPECT_EQ(calls.load(), 0) << label;  // the factor is left out: nothing to measure
    }
    EXPECT_EQ(summary.num_grounds_missing, 0) << label;
    EXPECT_EQ(testing::ReadTextFile(measuring_dir.File("trajectory.tum")),
              testing::ReadTextFile(all_dir.File("trajectory.tum")))
        << label;

    // Nothing to measure with: those frames are re-estimated without their normal, which on
    // the plane changes their poses (so the comparison above shows the grounds were used).
    const BaSummary without = RunBaOn(unmeasured, without_dir, BaOptions{});
    if (bend_deg == 0.0) {
      EXPECT_EQ(without.num_grounds_missing, num_unmeasured);
      EXPECT_NE(testing::ReadTextFile(without_dir.File("trajectory.tum")),
                testing::ReadTextFile(all_dir.File("trajectory.tum")));
    } else {
      EXPECT_EQ(without.num_grounds_missing, 0);
    }
  }
}

// A measurer that throws stops the BA with its exception (the background threads are joined).
TEST(RunBa, AGroundMeasurerErrorReachesTheCaller) {
  SparseMap map = NormalTestWorldMap(0.0);
  for (MapFrame& frame : map.frames) {
    if (frame.is_keyframe) continue;
    frame.ground = FrameGroundNormal();
    frame.ground.measured = false;
  }
  testing::TempDir dir;
  WriteSparseMap(dir.File(kSparseMapFileName), map);
  BaRunOptions options;
  options.directory = dir.path();
  options.verbose = false;
  options.measure_ground = [](int frame_index) -> FrameGroundNormal {
    throw InputError("left/" + std::to_string(frame_index) + ".png: unreadable");
  };
  EXPECT_THROW(RunBa(options), InputError);
}

}  // namespace
}  // namespace pavemap
