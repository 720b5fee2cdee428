#include "vo/run_vo.h"

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <thread>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "ba/sparse_map_io.h"
#include "core/error.h"
#include "features/textured_plane_world.h"
#include "io/json_file.h"
#include "io/trajectory_io.h"
#include "support/test_support.h"

namespace pavemap {
namespace {

// Writes a pavemap flight directory of the textured-plane world: frames 5 and 6 dropped
// from the frame list (a timestamp jump) and frame 10's left image corrupt.
void WriteFlight(const std::string& dir, const std::vector<Rigid3d>& poses, const StereoRig& rig) {
  testing::TexturedPlaneWorld world(rig, 23);
  std::filesystem::create_directories(dir + "/left");
  std::filesystem::create_directories(dir + "/right");
  nlohmann::json calibration = {{"camera_model", "pinhole"}, {"image_width", rig.width},
                                {"image_height", rig.height}, {"fx", rig.fx},
                                {"fy", rig.fy}, {"cx", rig.cx},
                                {"cy", rig.cy}, {"baseline_m", rig.baseline_m}};
  std::ofstream(dir + "/calibration.json") << calibration.dump(2);
  std::ofstream frames(dir + "/frames.csv");
  frames << "timestamp_s,left,right\n";
  char name[64];
  for (size_t k = 0; k < poses.size(); ++k) {
    if (k == 5 || k == 6) continue;
    cv::Mat left;
    cv::Mat right;
    world.Render(poses[k], &left, &right, 1.0, static_cast<unsigned>(k));
    std::snprintf(name, sizeof(name), "%06zu.png", k);
    cv::imwrite(dir + "/left/" + name, left);
    cv::imwrite(dir + "/right/" + name, right);
    if (k == 10) std::ofstream(dir + "/left/" + name, std::ios::trunc) << "not a png";
    frames << k / 30.0 << ",left/" << name << ",right/" << name << "\n";
  }
}

// The true ground normal of the flight's frame `frame_index`, as the stereo stage would
// measure it. Frame indices count the frame list, which lacks poses 5 and 6 (WriteFlight).
void SetTrueGround(const std::vector<Rigid3d>& poses, int frame_index, VoFrameInput* input) {
  const int pose = frame_index < 5 ? frame_index : frame_index + 2;
  input->ground.valid = true;
  input->ground.normal_in_cam = testing::TexturedPlaneWorld::NormalInCam(poses[pose]);
}

TEST(RunVoTest, DroppedAndCorruptFramesCompleteWithGapsAndFiles) {
  testing::TempDir temp;
  StereoRig rig;
  const std::vector<Rigid3d> poses = testing::MakeStraightFlight(16, 3.0, 2.0, 30.0, 23);
  const std::string flight = temp.File("flight");
  WriteFlight(flight, poses, rig);

  VoRunOptions options;
  options.flight_dir = flight;
  options.output_dir = temp.File("out");
  options.verbose = false;
  const VoRunSummary summary = RunVo(options, [&](const StereoFrame& frame, VoFrameInput* input) {
    SetTrueGround(poses, frame.index, input);
  });
  EXPECT_EQ(summary.num_frames, 14);
  EXPECT_EQ(summary.num_loaded, 13);
  EXPECT_EQ(summary.num_tracked, 13);
  EXPECT_EQ(summary.num_gaps, 1);

  const SparseMap map = ReadSparseMap(options.output_dir + "/" + kSparseMapFileName);
  EXPECT_EQ(map.frames.size(), 13u);
  EXPECT_GT(map.observations.size(), 1000u);
  const std::vector<StampedPose> trajectory = ReadTumTrajectory(options.output_dir + "/trajectory.tum");
  ASSERT_EQ(trajectory.size(), 13u);
  EXPECT_FALSE(ReadTumTrajectory(options.output_dir + "/keyframes.tum").empty());
  // The pose after the dropped frames (k = 7, 0.1 s after k = 4) is still right.
  const Rigid3d truth_7 = testing::CamFromFirstCam(poses[7], poses[0]);
  EXPECT_NEAR(trajectory[5].timestamp_s, 7 / 30.0, 1e-6);
  EXPECT_LT((trajectory[5].pose.translation - truth_7.Inverse().translation).norm(), 0.02);

  const nlohmann::json report = ReadJsonFile(options.output_dir + "/" + kVoReportFileName);
  ASSERT_EQ(report["report"]["gaps"].size(), 1u);
  EXPECT_EQ(report["report"]["gaps"][0]["first_frame"], 8);  // list index of image 10
  EXPECT_EQ(report["report"]["gaps"][0]["reason"], "too_few_features");
  EXPECT_EQ(report["summary"]["input_warnings"].size(), 1u);
  // Images 5 and 6 are missing from the frame list: one input gap of two frames.
  ASSERT_EQ(report["summary"]["dropped_frames"].size(), 1u);
  EXPECT_EQ(report["summary"]["dropped_frames"][0]["after_frame"], 4);
  EXPECT_EQ(report["summary"]["dropped_frames"][0]["missing_frames"], 2);
  EXPECT_EQ(report["report"]["frames"].size(), 14u);
}

std::string ReadBytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream bytes;
  bytes << in.rdbuf();
  return bytes.str();
}

// Prefetch threads preprocess frames out of order (here the even frames are made slow, so
// later frames finish first); the VO must still see them in order and write the same bytes.
TEST(RunVoTest, PrefetchThreadsGiveByteIdenticalOutputs) {
  testing::TempDir temp;
  StereoRig rig;
  const std::vector<Rigid3d> poses = testing::MakeStraightFlight(16, 3.0, 2.0, 30.0, 23);
  const std::string flight = temp.File("flight");
  WriteFlight(flight, poses, rig);
  const auto preprocess = [&](const StereoFrame& frame, VoFrameInput* input) {
    if (frame.index % 2 == 0) std::this_thread::sleep_for(std::chrono::milliseconds(20));
    SetTrueGround(poses, frame.index, input);
  };
  std::vector<std::string> maps, trajectories, gaps, warnings;
  for (const int threads : {-1, 1, 3}) {
    VoRunOptions options;
    options.flight_dir = flight;
    options.output_dir = temp.File("out" + std::to_string(threads));
    options.verbose = false;
    options.prefetch_threads = threads;
    const VoRunSummary summary = RunVo(options, preprocess);
    EXPECT_EQ(summary.num_loaded, 13) << threads;
    maps.push_back(ReadBytes(options.output_dir + "/" + kSparseMapFileName));
    trajectories.push_back(ReadBytes(options.output_dir + "/trajectory.tum"));
    const nlohmann::json report = ReadJsonFile(options.output_dir + "/" + kVoReportFileName);
    gaps.push_back(report["report"]["gaps"].dump());
    warnings.push_back(report["summary"]["input_warnings"].dump());
  }
  ASSERT_FALSE(maps[0].empty());
  for (size_t k = 1; k < maps.size(); ++k) {
    EXPECT_EQ(maps[k], maps[0]) << k;
    EXPECT_EQ(trajectories[k], trajectories[0]) << k;
    EXPECT_EQ(gaps[k], gaps[0]) << k;
    EXPECT_EQ(warnings[k], warnings[0]) << k;
  }
}

// Under the strict policy the corrupt frame stops the run with its InputError, also when
// the frame was loaded by a prefetch thread (no hang, no lost exception).
TEST(RunVoTest, PrefetchedFrameErrorReachesTheCaller) {
  testing::TempDir temp;
  StereoRig rig;
  const std::vector<Rigid3d> poses = testing::MakeStraightFlight(16, 3.0, 2.0, 30.0, 23);
  const std::string flight = temp.File("flight");
  WriteFlight(flight, poses, rig);
  VoRunOptions options;
  options.flight_dir = flight;
  options.output_dir = temp.File("out");
  options.verbose = false;
  options.input.bad_frame_policy = BadInputPolicy::kStrict;
  options.prefetch_threads = 2;
  try {
    RunVo(options, nullptr);
    FAIL() << "expected an InputError";
  } catch (const InputError& error) {
    EXPECT_NE(std::string(error.what()).find("000010.png"), std::string::npos) << error.what();
  }
}


// A stand-in for the stereo plane fit: a deterministic function of the pair alone.
FrameGroundNormal GroundOfImages(const cv::Mat& left, const cv::Mat& right) {
  FrameGroundNormal ground;
  ground.normal_in_cam =
      Eigen::Vector3d(cv::mean(left)[0] / 1000.0, cv::mean(right)[0] / 1000.0, -1.0);
  ground.distance_m = 2.0 + cv::mean(left)[0] / 255.0;
  ground.valid = true;
  return ground;
}

// Without the normal factor RunVo measures only the keyframes' grounds, after they are made:
// the map is what measuring every frame gives, except that the other frames' grounds are
// unmeasured; the trajectory is the same to the byte, whether or not the measuring runs on
// a thread of its own. With the factor every loaded frame is measured before it is tracked.
TEST(RunVoTest, WithoutTheFactorOnlyKeyframesAreMeasured) {
  testing::TempDir temp;
  StereoRig rig;
  const std::vector<Rigid3d> poses = testing::MakeStraightFlight(16, 3.0, 2.0, 30.0, 23);
  const std::string flight = temp.File("flight");
  WriteFlight(flight, poses, rig);
  // `calls` counts the measurer's calls (not used when the preprocess sets every ground).
  const auto run = [&](const std::string& name, double normal_weight, int prefetch_threads,
                       bool every_frame_in_preprocess, std::atomic<int>* calls) {
    VoRunOptions options;
    options.flight_dir = flight;
    options.output_dir = temp.File(name);
    options.verbose = false;
    options.prefetch_threads = prefetch_threads;
    options.vo.normal_weight = normal_weight;
    if (every_frame_in_preprocess) {
      RunVo(options, [](const StereoFrame& frame, VoFrameInput* input) {
        input->ground = GroundOfImages(frame.left_gray, frame.right_gray);
      });
    } else {
      RunVo(options, nullptr, [calls](const cv::Mat& left, const cv::Mat& right) {
        ++*calls;
        return GroundOfImages(left, right);
      });
    }
    return options.output_dir;
  };
  std::atomic<int> calls_background{0}, calls_inline{0}, calls_factor{0};
  const std::string every = run("every", 0.0, 2, true, nullptr);
  const std::string background = run("background", 0.0, 2, false, &calls_background);
  const std::string inline_dir = run("inline", 0.0, -1, false, &calls_inline);

  const SparseMap all = ReadSparseMap(every + "/" + kSparseMapFileName);
  const SparseMap keyframes_only = ReadSparseMap(background + "/" + kSparseMapFileName);
  ASSERT_EQ(all.frames.size(), keyframes_only.frames.size());
  int num_keyframes = 0;
  for (size_t i = 0; i < all.frames.size(); ++i) {
    const FrameGroundNormal& expected = all.frames[i].ground;
    const FrameGroundNormal& got = keyframes_only.frames[i].ground;
    ASSERT_TRUE(expected.measured);
    if (all.frames[i].is_keyframe) {
      ++num_keyframes;
      EXPECT_TRUE(got.measured) << i;
      EXPECT_EQ(got.valid, expected.valid) << i;
      EXPECT_EQ(got.normal_in_cam, expected.normal_in_cam) << i;
      EXPECT_EQ(got.distance_m, expected.distance_m) << i;
    } else {
      EXPECT_FALSE(got.measured) << i;
      EXPECT_FALSE(got.valid) << i;
    }
  }
  ASSERT_GT(num_keyframes, 1);
  ASSERT_LT(num_keyframes, static_cast<int>(all.frames.size()));
  EXPECT_EQ(calls_background.load(), num_keyframes);
  EXPECT_EQ(calls_inline.load(), num_keyframes);
  // n_w: the first keyframe's ground turned by that keyframe's pose when it was made.
  EXPECT_EQ(keyframes_only.normal_in_world, all.normal_in_world);
  EXPECT_GT(all.normal_in_world.norm(), 0.5);
  EXPECT_EQ(ReadBytes(background + "/trajectory.tum"), ReadBytes(every + "/trajectory.tum"));
  EXPECT_EQ(ReadBytes(inline_dir + "/" + kSparseMapFileName),
            ReadBytes(background + "/" + kSparseMapFileName));

  const std::string factor = run("factor", 1000.0, 2, false, &calls_factor);
  EXPECT_EQ(calls_factor.load(), 13);  // every loaded frame
  for (const MapFrame& frame : ReadSparseMap(factor + "/" + kSparseMapFileName).frames) {
    EXPECT_TRUE(frame.ground.measured);
    EXPECT_TRUE(frame.ground.valid);
  }
}

}  // namespace
}  // namespace pavemap
