#include "vo/stereo_odometry.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <memory>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <iostream>
#include <random>
#include <sstream>
#include <thread>

#include "ba/sparse_map_io.h"
#include "core/error.h"
#include "features/textured_plane_world.h"
#include "support/test_support.h"

namespace pavemap {
namespace {

constexpr double kDeg = M_PI / 180.0;

struct PoseErrors {
  double max_position_m = 0.0;
  double max_rotation_deg = 0.0;
};

// A flight over the textured plane, with the true ground normal per frame (optionally noisy).
class SyntheticFlight {
 public:
  SyntheticFlight(int num_frames, unsigned seed, double altitude_m = 3.0, double speed_m_s = 2.5)
      : world_(rig_, seed), poses_(testing::MakeStraightFlight(num_frames, altitude_m, speed_m_s,
                                                               30.0, seed)) {}

  VoFrameInput Frame(int k, double normal_noise_deg = 0.0, unsigned noise_seed = 0) const {
    VoFrameInput input;
    input.frame_index = k;
    input.timestamp_s = k / 30.0;
    world_.Render(poses_[k], &input.left_gray, &input.right_gray, 1.0, 100 + k);
    input.ground.valid = true;
    Eigen::Vector3d normal = testing::TexturedPlaneWorld::NormalInCam(poses_[k]);
    if (normal_noise_deg > 0.0) {
      std::mt19937 rng(noise_seed * 1000 + k);
      std::normal_distribution<double> noise(0.0, normal_noise_deg * kDeg);
      normal = (Eigen::AngleAxisd(noise(rng), Eigen::Vector3d::UnitX()) *
                Eigen::AngleAxisd(noise(rng), Eigen::Vector3d::UnitY()) * normal);
    }
    input.ground.normal_in_cam = normal;
    input.ground.distance_m = 3.0;
    return input;
  }

  // Compares the VO's trajectory (odometry world = first tracked camera) with the truth.
  PoseErrors Compare(const StereoOdometry& vo, int first_tracked = 0) const {
    PoseErrors errors;
    for (const MapFrame& frame : vo.map().frames) {
      const Rigid3d truth =
          testing::CamFromFirstCam(poses_[frame.frame_index], poses_[first_tracked]);
      const double position = (frame.cam_from_world.Inverse().translation -
                               truth.Inverse().translation).norm();
      const double rotation =
          RotationAngleBetween(frame.cam_from_world.rotation, truth.rotation) / kDeg;
      errors.max_position_m = std::max(errors.max_position_m, position);
      errors.max_rotation_deg = std::max(errors.max_rotation_deg, rotation);
    }
    return errors;
  }

  const StereoRig& rig() const { return rig_; }
  const std::vector<Rigid3d>& poses() const { return poses_; }

 private:
  StereoRig rig_;
  testing::TexturedPlaneWorld world_;
  std::vector<Rigid3d> poses_;
};

// The VO of the paper: the normal factor on (the default VO is the plain stereo VO, λ = 0).
VoOptions PaperVoOptions() {
  VoOptions options;
  options.normal_weight = 10000.0;
  return options;
}

TEST(StereoOdometryTest, TwoFramesRecoverTheKnownMotion) {
  SyntheticFlight flight(2, 5);
  StereoOdometry vo(flight.rig(), VoOptions{});
  EXPECT_TRUE(vo.Track(flight.Frame(0)));
  EXPECT_TRUE(vo.Track(flight.Frame(1)));
  ASSERT_EQ(vo.map().frames.size(), 2u);
  EXPECT_TRUE(vo.map().frames[0].is_keyframe);
  // The first camera defines the world frame.
  EXPECT_LT(vo.map().frames[0].cam_from_world.translation.norm(), 1e-12);
  const PoseErrors errors = flight.Compare(vo);
  EXPECT_LT(errors.max_position_m, 0.01);
  EXPECT_LT(errors.max_rotation_deg, 0.1);
  EXPECT_GT(vo.report().frames[1].inliers, 200);
}

class TenFrameWorld : public ::testing::TestWithParam<bool> {};

TEST_P(TenFrameWorld, TrackingRecoversTheKnownPoses) {
  SyntheticFlight flight(10, 9);
  StereoOdometry vo(flight.rig(), GetParam() ? PaperVoOptions() : VoOptions{});
  for (int k = 0; k < 10; ++k) EXPECT_TRUE(vo.Track(flight.Frame(k))) << k;
  ASSERT_EQ(vo.map().frames.size(), 10u);
  EXPECT_TRUE(vo.report().gaps.empty());
  const PoseErrors errors = flight.Compare(vo);
  EXPECT_LT(errors.max_position_m, 0.015);
  EXPECT_LT(errors.max_rotation_deg, 0.15);
  // The map is consistent: every observation refers to a frame and a landmark.
  const SparseMap& map = vo.map();
  EXPECT_GT(map.landmarks.size(), 200u);
  for (const StereoObservation& observation : map.observations) {
    ASSERT_GE(observation.frame_id, 0);
    ASSERT_LT(observation.frame_id, static_cast<int>(map.frames.size()));
    ASSERT_GE(observation.landmark_id, 0);
    ASSERT_LT(observation.landmark_id, static_cast<int>(map.landmarks.size()));
  }
  EXPECT_EQ(vo.Trajectory().size(), 10u);
  EXPECT_GE(vo.KeyframeTrajectory().size(), 1u);
  EXPECT_EQ(vo.report().normal_weight > 0.0, GetParam());
}

INSTANTIATE_TEST_SUITE_P(PlainAndWithNormalFactor, TenFrameWorld, ::testing::Bool());

TEST(StereoOdometryTest, GlobalNormalConvergesToAKnownTilt) {
  // The first camera is tilted 6° from nadir, so n_w (in the first camera's frame) is tilted
  // by that much from (0, 0, -1). Frame normals carry 0.5° noise; n_w estimated over the first
  // Δ keyframes must land closer to the truth than the first frame's noisy normal.
  const int num_frames = 45;
  SyntheticFlight flight(num_frames, 21);
  VoOptions options = PaperVoOptions();
  options.keyframe_max_frames = 3;  // many keyframes quickly
  options.normal_window_keyframes = 10;
  StereoOdometry vo(flight.rig(), options);
  for (int k = 0; k < num_frames; ++k) vo.Track(flight.Frame(k, 0.5, 3));
  const Eigen::Vector3d truth =
      testing::TexturedPlaneWorld::NormalInCam(flight.poses()[0]);  // world = first camera
  const VoReport& report = vo.report();
  EXPECT_TRUE(report.normal_fixed);
  const double initial_error =
      std::acos(std::min(1.0, report.initial_normal_in_world.dot(truth))) / kDeg;
  const double final_error = std::acos(std::min(1.0, report.normal_in_world.dot(truth))) / kDeg;
  EXPECT_LT(final_error, 0.3) << "initial " << initial_error;
  EXPECT_LT(final_error, initial_error);
}

TEST(StereoOdometryTest, BlackFrameInTheMiddleIsAGapAndTrackingResumes) {
  const int num_frames = 24;
  SyntheticFlight flight(num_frames, 13);
  StereoOdometry vo(flight.rig(), VoOptions{});
  for (int k = 0; k < num_frames; ++k) {
    VoFrameInput input = flight.Frame(k);
    if (k == 12) {
      input.left_gray.setTo(0);
      input.right_gray.setTo(0);
      input.ground.valid = false;
    }
    const bool tracked = vo.Track(input);
    EXPECT_EQ(tracked, k != 12) << k;
  }
  const VoReport& report = vo.report();
  ASSERT_EQ(report.gaps.size(), 1u);
  EXPECT_EQ(report.gaps[0].first_frame_index, 12);
  EXPECT_EQ(report.gaps[0].last_frame_index, 12);
  EXPECT_EQ(report.gaps[0].reason, TrackingLossReason::kTooFewFeatures);
  EXPECT_EQ(vo.map().frames.size(), static_cast<size_t>(num_frames - 1));
  const PoseErrors errors = flight.Compare(vo);
  EXPECT_LT(errors.max_position_m, 0.03);
  EXPECT_LT(errors.max_rotation_deg, 0.3);
  const nlohmann::ordered_json json = VoReportToJson(report);
  EXPECT_EQ(json["gaps"].size(), 1u);
  EXPECT_EQ(json["gaps"][0]["reason"], "too_few_features");
  EXPECT_EQ(json["frames"].size(), static_cast<size_t>(num_frames));
}

TEST(StereoOdometryTest, LongBlackoutReinitialisesAndBridgesTheGap) {
  // Ten dark frames: the old map is out of view when the images return, so the VO must
  // re-initialise from stereo, with the motion model carrying the world frame across.
  const int num_frames = 40;
  SyntheticFlight flight(num_frames, 17);
  VoOptions options;
  StereoOdometry vo(flight.rig(), options);
  for (int k = 0; k < num_frames; ++k) {
    VoFrameInput input = flight.Frame(k);
    if (k >= 15 && k < 25) {
      input.left_gray.setTo(0);
      input.right_gray.setTo(0);
    }
    vo.Track(input);
  }
  const VoReport& report = vo.report();
  ASSERT_EQ(report.gaps.size(), 1u);
  EXPECT_EQ(report.gaps[0].first_frame_index, 15);
  EXPECT_GE(report.gaps[0].last_frame_index, 24);
  EXPECT_EQ(report.frames.size(), static_cast<size_t>(num_frames));
  // Every frame after the gap is tracked, and the bridge keeps the world frame: the error
  // grows by about the motion-model extrapolation error, not arbitrarily.
  EXPECT_TRUE(report.frames.back().tracked);
  const PoseErrors errors = flight.Compare(vo);
  EXPECT_LT(errors.max_position_m, 0.5);
}

TEST(StereoOdometryTest, RejectsWrongImageType) {
  StereoRig rig;
  StereoOdometry vo(rig, VoOptions{});
  VoFrameInput input;
  input.left_gray = cv::Mat(rig.height, rig.width, CV_8UC3);
  input.right_gray = cv::Mat(rig.height, rig.width, CV_8UC3);
  EXPECT_THROW(vo.Track(input), std::invalid_argument);
}

void ExpectSameFeatures(const VoFrameFeatures& a, const VoFrameFeatures& b, int k) {
  ASSERT_EQ(a.left.keypoints.size(), b.left.keypoints.size()) << k;
  for (size_t i = 0; i < a.left.keypoints.size(); ++i) {
    EXPECT_EQ(a.left.keypoints[i].pt, b.left.keypoints[i].pt) << k << " " << i;
    EXPECT_EQ(a.left.keypoints[i].octave, b.left.keypoints[i].octave) << k << " " << i;
    EXPECT_EQ(a.left.keypoints[i].angle, b.left.keypoints[i].angle) << k << " " << i;
  }
  ASSERT_EQ(a.left.descriptors.size(), b.left.descriptors.size()) << k;
  EXPECT_EQ(cv::norm(a.left.descriptors, b.left.descriptors, cv::NORM_HAMMING), 0.0) << k;
  EXPECT_EQ(a.u_right, b.u_right) << k;
  EXPECT_EQ(a.stereo_points, b.stereo_points) << k;
}

// RunVo computes the front end on its prefetch threads, several frames at once, and hands it
// to Track with the frame: the features must not depend on the thread or on extracting the
// two images side by side, and Track must give the same map as when it extracts them itself.
TEST(StereoOdometryTest, PrecomputedFrontEndOnOtherThreadsGivesTheSameMap) {
  constexpr int kFrames = 12;
  SyntheticFlight flight(kFrames, 4);
  const VoOptions options;
  const VoFrontEnd front_end(flight.rig(), options);
  std::vector<VoFrameInput> inputs;
  for (int k = 0; k < kFrames; ++k) inputs.push_back(flight.Frame(k));

  // Three threads share the one front end, each taking every third frame.
  std::vector<VoFrameFeatures> threaded(kFrames);
  std::vector<std::thread> threads;
  for (int t = 0; t < 3; ++t) {
    threads.emplace_back([&, t] {
      for (int k = t; k < kFrames; k += 3) threaded[k] = front_end.Compute(inputs[k], false);
    });
  }
  for (std::thread& thread : threads) thread.join();
  for (int k = 0; k < kFrames; ++k) {
    const VoFrameFeatures parallel = front_end.Compute(inputs[k], true);
    EXPECT_GT(parallel.stereo_points, 300) << k;
    // Frames wait in a queue: the pyramid is released unless tracking aligns to templates.
    EXPECT_EQ(parallel.left.pyramid.empty(), !options.align_tracked_features) << k;
    ExpectSameFeatures(parallel, threaded[k], k);
  }

  StereoOdometry inline_vo(flight.rig(), options);
  StereoOdometry prefetched_vo(flight.rig(), options);
  for (int k = 0; k < kFrames; ++k) {
    VoFrameInput with_features = inputs[k];
    with_features.features = std::make_shared<const VoFrameFeatures>(threaded[k]);
    EXPECT_EQ(inline_vo.Track(inputs[k]), prefetched_vo.Track(with_features)) << k;
    EXPECT_EQ(prefetched_vo.report().frames[k].features, threaded[k].left.size()) << k;
  }
  testing::TempDir dir;
  inline_vo.WriteMap(dir.File("inline.bin"));
  prefetched_vo.WriteMap(dir.File("prefetched.bin"));
  const std::string inline_map = testing::ReadTextFile(dir.File("inline.bin"));
  EXPECT_GT(inline_map.size(), 1000u);
  EXPECT_TRUE(inline_map == testing::ReadTextFile(dir.File("prefetched.bin")));
  ASSERT_EQ(inline_vo.Trajectory().size(), static_cast<size_t>(kFrames));
  EXPECT_EQ(inline_vo.KeyframeTrajectory().size(), prefetched_vo.KeyframeTrajectory().size());

  // The front end rejects what Track rejects, with the same exception type.
  VoFrameInput wrong = inputs[0];
  wrong.disparity = cv::Mat(3, 3, CV_32FC1, cv::Scalar(1.0f));
  EXPECT_THROW(front_end.Compute(wrong, false), std::invalid_argument);
}

TEST(VoOptionsTest, JsonRoundTripAndErrors) {
  VoOptions options;
  options.normal_weight = 0.0;
  options.features.max_features = 900;
  options.stereo.prior_window_px = 1.5;
  options.align_tracked_features = true;
  options.alignment_half_window_px = 4;
  VoOptions read;
  VoOptionsFromJson(nlohmann::json::parse(VoOptionsToJson(options).dump()), "test", &read);
  EXPECT_EQ(read.normal_weight, 0.0);
  EXPECT_EQ(read.features.max_features, 900);
  EXPECT_EQ(read.stereo.prior_window_px, 1.5);
  EXPECT_TRUE(read.align_tracked_features);
  EXPECT_EQ(read.alignment_half_window_px, 4);
  EXPECT_EQ(VoOptionsToJson(read).dump(), VoOptionsToJson(options).dump());
  EXPECT_THROW(VoOptionsFromJson({{"normal_wieght", 1.0}}, "cfg.json: section 'vo'", &read),
               InputError);
  EXPECT_THROW(VoOptionsFromJson({{"features", {{"levels", 3}}}}, "cfg", &read), InputError);
  options.normal_weight = -1.0;
  EXPECT_THROW(options.Check(), std::invalid_argument);
  options.normal_weight = 0.0;
  options.alignment_half_window_px = 1;
  EXPECT_THROW(options.Check(), std::invalid_argument);
}


// map.bin is streamed from the tracker's records (WriteMap); it must be the file that the
// built map would give, keyframe and tracked-frame observations alike.
TEST(StereoOdometryTest, StreamedMapFileEqualsTheBuiltMap) {
  SyntheticFlight flight(12, 4);
  StereoOdometry vo(flight.rig(), VoOptions{});
  for (int k = 0; k < 12; ++k) vo.Track(flight.Frame(k));
  testing::TempDir dir;
  const StereoOdometry::MapCounts counts = vo.WriteMap(dir.File("map.bin"));
  const SparseMap& map = vo.map();
  EXPECT_EQ(counts.frames, map.frames.size());
  EXPECT_EQ(counts.landmarks, map.landmarks.size());
  EXPECT_EQ(counts.observations, map.observations.size());
  int tracked_frame_observations = 0;
  for (const StereoObservation& observation : map.observations) {
    if (!map.frames[observation.frame_id].is_keyframe) ++tracked_frame_observations;
  }
  EXPECT_GT(tracked_frame_observations, 100);
  EXPECT_TRUE(testing::ReadTextFile(dir.File("map.bin")) == SerializeSparseMap(map));
}


// The errors of the VO's observations against the true projections of their landmarks'
// true points (where the first observation's ray meets the ground), over the observations
// after each landmark's first: the median length and the per-axis RMS of the image position
// error in pixels of each observation's pyramid level, and the RMS of the disparity error.
struct ObservationErrors {
  double position_median_px = 0.0;
  double position_rms_px = 0.0;
  double disparity_rms_px = 0.0;
  int count = 0;
};

ObservationErrors ObservationErrorsAgainstTruth(const SyntheticFlight& flight,
                                                const SparseMap& map, double scale_factor) {
  const StereoRig& rig = flight.rig();
  std::vector<std::vector<const StereoObservation*>> by_landmark(map.landmarks.size());
  for (const StereoObservation& observation : map.observations) {
    by_landmark[observation.landmark_id].push_back(&observation);
  }
  std::vector<double> position_errors;
  double disparity_sum = 0.0;
  ObservationErrors errors;
  for (std::vector<const StereoObservation*>& seen : by_landmark) {
    if (seen.size() < 2) continue;
    std::sort(seen.begin(), seen.end(), [](const StereoObservation* a, const StereoObservation* b) {
      return a->frame_id < b->frame_id;
    });
    const Rigid3d& first_from_scene = flight.poses()[map.frames[seen[0]->frame_id].frame_index];
    const Eigen::Vector3d ray((seen[0]->measurement.x() - rig.cx) / rig.fx,
                              (seen[0]->measurement.y() - rig.cy) / rig.fy, 1.0);
    const Rigid3d scene_from_first = first_from_scene.Inverse();
    const Eigen::Vector3d origin = scene_from_first.translation;
    const Eigen::Vector3d direction = scene_from_first.rotation * ray;
    const Eigen::Vector3d point_in_scene = origin - origin.z() / direction.z() * direction;
    for (size_t i = 1; i < seen.size(); ++i) {
      const Rigid3d& cam_from_scene = flight.poses()[map.frames[seen[i]->frame_id].frame_index];
      const Eigen::Vector3d truth = rig.ProjectStereo(cam_from_scene * point_in_scene);
      const Eigen::Vector3d& measured = seen[i]->measurement;
      const double level_px = std::pow(scale_factor, seen[i]->octave);
      position_errors.push_back((measured.head<2>() - truth.head<2>()).norm() / level_px);
      if (seen[i]->has_right) {
        const double disparity_error =
            (measured.x() - measured.z()) - (truth.x() - truth.z());
        disparity_sum += disparity_error * disparity_error;
      }
      ++errors.count;
    }
  }
  if (errors.count == 0) return errors;
  double position_sum = 0.0;
  for (double error : position_errors) position_sum += error * error;
  errors.position_rms_px = std::sqrt(position_sum / (2.0 * errors.count));
  errors.disparity_rms_px = std::sqrt(disparity_sum / errors.count);
  std::nth_element(position_errors.begin(), position_errors.begin() + errors.count / 2,
                   position_errors.end());
  errors.position_median_px = position_errors[errors.count / 2];
  return errors;
}

// A FAST corner is off its landmark's true projection by its whole-pixel quantisation
// (σ = 1/√12 ≈ 0.29 px per axis of its level, plus the detector's own jitter); aligned to the
// landmark's template, every observation measures the template's centre, so the error is
// the alignment's (image noise), several times smaller: the median falls tenfold. About 1 %
// stay a few tenths of a pixel off (alignments rejected or caught on other texture), so the
// RMS falls by less. The disparity keeps its accuracy.
TEST(StereoOdometryTest, AlignedFeaturesMeasureTheirLandmarksToASmallFractionOfAPixel) {
  constexpr int kFrames = 30;
  SyntheticFlight flight(kFrames, 12);
  VoOptions corner_options;
  corner_options.align_tracked_features = false;
  VoOptions aligned_options;
  aligned_options.align_tracked_features = true;
  StereoOdometry corners(flight.rig(), corner_options);
  StereoOdometry aligned(flight.rig(), aligned_options);
  for (int k = 0; k < kFrames; ++k) {
    const VoFrameInput input = flight.Frame(k);
    ASSERT_TRUE(corners.Track(input)) << k;
    ASSERT_TRUE(aligned.Track(input)) << k;
  }
  // The report counts the moved matches (most of them; none without the option).
  EXPECT_GT(aligned.report().frames.back().aligned, 0.8 * aligned.report().frames.back().matches);
  EXPECT_EQ(corners.report().frames.back().aligned, 0);
  const double scale_factor = corner_options.features.scale_factor;
  const ObservationErrors corner_errors =
      ObservationErrorsAgainstTruth(flight, corners.map(), scale_factor);
  const ObservationErrors aligned_errors =
      ObservationErrorsAgainstTruth(flight, aligned.map(), scale_factor);
  ASSERT_GT(corner_errors.count, 1000);
  ASSERT_GT(aligned_errors.count, 1000);
  EXPECT_GT(corner_errors.position_median_px, 0.3);
  EXPECT_LT(aligned_errors.position_median_px, 0.1);
  EXPECT_LT(aligned_errors.position_rms_px, 0.5 * corner_errors.position_rms_px);
  EXPECT_LT(aligned_errors.disparity_rms_px, 1.2 * corner_errors.disparity_rms_px);
  std::cout << "observation error (level px), corners / aligned: median "
            << corner_errors.position_median_px << " / " << aligned_errors.position_median_px
            << ", RMS " << corner_errors.position_rms_px << " / " << aligned_errors.position_rms_px
            << "; disparity RMS " << corner_errors.disparity_rms_px << " / "
            << aligned_errors.disparity_rms_px << " px\n";
}

// The optical flow assumes constant brightness. With the exposure rising 2 % per frame
// (landmarks live for 6-15 frames here), the templates given the image's gain and offset keep
// the alignment as accurate as under constant light; without, it is less accurate.
TEST(StereoOdometryTest, AlignmentFollowsABrightnessChange) {
  constexpr int kFrames = 30;
  SyntheticFlight flight(kFrames, 12);
  VoOptions normalized_options;
  normalized_options.align_tracked_features = true;
  VoOptions constant_options = normalized_options;
  constant_options.alignment_normalize_gain = false;
  StereoOdometry normalized(flight.rig(), normalized_options);
  StereoOdometry constant(flight.rig(), constant_options);
  for (int k = 0; k < kFrames; ++k) {
    VoFrameInput input = flight.Frame(k);
    const double gain = 1.0 + 0.02 * k;
    input.left_gray.convertTo(input.left_gray, CV_8UC1, gain);
    input.right_gray.convertTo(input.right_gray, CV_8UC1, gain);
    ASSERT_TRUE(normalized.Track(input)) << k;
    ASSERT_TRUE(constant.Track(input)) << k;
  }
  const double scale_factor = normalized_options.features.scale_factor;
  const ObservationErrors normalized_errors =
      ObservationErrorsAgainstTruth(flight, normalized.map(), scale_factor);
  const ObservationErrors constant_errors =
      ObservationErrorsAgainstTruth(flight, constant.map(), scale_factor);
  std::cout << "aligned observation error (level px) under a brightness ramp, normalised / "
               "not: median "
            << normalized_errors.position_median_px << " / " << constant_errors.position_median_px
            << ", RMS " << normalized_errors.position_rms_px << " / "
            << constant_errors.position_rms_px << "\n";
  EXPECT_LT(normalized_errors.position_median_px, 0.1);
  EXPECT_LT(normalized_errors.position_median_px, 0.8 * constant_errors.position_median_px);
}

class SpillingWorld : public ::testing::TestWithParam<bool> {};

// Keyframes and landmarks that tracking has left go to the spill file and come back when the
// flight returns over the same road. Out and back over the textured plane, with every
// keyframe but the newest and the ones just used spilled at each keyframe: the way back
// re-tracks the way out's landmarks, so spilled keyframes and landmarks are read back, and
// the result (map.bin, the map, the trajectory) must equal keeping everything in memory.
TEST_P(SpillingWorld, SpillingKeyframesAndLandmarksChangesNothing) {
  constexpr int kOut = 24;
  SyntheticFlight flight(kOut, 8);
  std::vector<VoFrameInput> inputs;
  for (int i = 0; i < 2 * kOut - 1; ++i) {
    VoFrameInput input = flight.Frame(i < kOut ? i : 2 * kOut - 2 - i);
    input.frame_index = i;
    input.timestamp_s = i / 30.0;
    inputs.push_back(input);
  }
  VoOptions options;
  options.keyframe_max_frames = 2;  // many keyframes: many to spill
  // With alignment the landmarks' templates are spilled and read back too.
  options.align_tracked_features = GetParam();
  VoSpillOptions in_memory;
  in_memory.resident_keyframes = 0;
  VoSpillOptions tiny;
  tiny.resident_keyframes = 1;
  tiny.buffer_bytes = 4096;  // records cross the buffer and file boundary
  StereoOdometry kept(flight.rig(), options, in_memory);
  StereoOdometry spilled(flight.rig(), options, tiny);
  for (size_t i = 0; i < inputs.size(); ++i) {
    EXPECT_EQ(kept.Track(inputs[i]), spilled.Track(inputs[i])) << i;
  }
  const VoSpillStats& stats = spilled.report().spill;
  EXPECT_GT(spilled.report().num_keyframes, 15);
  EXPECT_GT(stats.keyframes_spilled, 5);
  EXPECT_GT(stats.keyframes_reloaded, 0);  // the way back reached spilled keyframes
  EXPECT_GT(stats.landmarks_spilled, 200);
  EXPECT_GT(stats.landmarks_reloaded, 0);
  EXPECT_LT(stats.max_resident_keyframes, spilled.report().num_keyframes);
  EXPECT_FALSE(stats.memory_only);
  EXPECT_EQ(kept.report().spill.keyframes_spilled, 0);
  EXPECT_EQ(kept.report().spill.landmarks_spilled, 0);

  testing::TempDir dir;
  kept.WriteMap(dir.File("kept.bin"));
  spilled.WriteMap(dir.File("spilled.bin"));
  const std::string kept_map = testing::ReadTextFile(dir.File("kept.bin"));
  EXPECT_GT(kept_map.size(), 10000u);
  EXPECT_TRUE(kept_map == testing::ReadTextFile(dir.File("spilled.bin")));
  // map() reads the spilled records as well; it is what map.bin holds.
  EXPECT_TRUE(SerializeSparseMap(spilled.map()) == kept_map);
  const std::vector<StampedPose> kept_poses = kept.Trajectory();
  const std::vector<StampedPose> spilled_poses = spilled.Trajectory();
  ASSERT_EQ(kept_poses.size(), spilled_poses.size());
  for (size_t i = 0; i < kept_poses.size(); ++i) {
    EXPECT_EQ(kept_poses[i].pose.translation, spilled_poses[i].pose.translation) << i;
    EXPECT_EQ(kept_poses[i].pose.rotation.coeffs(), spilled_poses[i].pose.rotation.coeffs()) << i;
  }
  // The way back is tracked against the way out's map: it ends near the first camera.
  EXPECT_LT(spilled_poses.back().pose.translation.norm(), 0.1);
}

INSTANTIATE_TEST_SUITE_P(CornersAndAlignedFeatures, SpillingWorld, ::testing::Bool());

// vo_report.json's per-frame entries are streamed into the file: the bytes must be those of
// dumping the whole document (nested as RunVo nests it, at the top, and with no frames).
TEST(VoReportTest, StreamedFramesEqualTheDumpedDocument) {
  VoReport report;
  for (int k = 0; k < 3; ++k) {
    VoFrameStats frame;
    frame.frame_index = 10 + k;
    frame.timestamp_s = k / 3.0;
    frame.tracked = k != 1;
    frame.keyframe = k == 0;
    frame.inliers = 100 * k;
    frame.tracking_ms = 1.0 / (k + 7);
    report.frames.push_back(frame);
  }
  report.gaps.push_back(TrackingGap{11, 11, 1.0 / 3.0, 1.0 / 3.0, TrackingLossReason::kTooFewMatches, false});
  report.spill.landmarks_spilled = 5;
  for (bool empty : {false, true}) {
    if (empty) report.frames.clear();
    nlohmann::ordered_json whole;
    whole["flight"] = "f";
    whole["report"] = VoReportToJson(report);
    whole["after"] = {1, 2};
    nlohmann::ordered_json streamed = whole;
    streamed["report"] = VoReportToJson(report, false);
    std::ostringstream out;
    WriteJsonWithVoFrames(out, streamed, report, 2);
    EXPECT_EQ(out.str(), whole.dump(2) + "\n") << empty;
    std::ostringstream top;
    WriteJsonWithVoFrames(top, VoReportToJson(report, false), report, 1);
    EXPECT_EQ(top.str(), VoReportToJson(report).dump(2) + "\n") << empty;
  }
  EXPECT_THROW(WriteJsonWithVoFrames(std::cout, nlohmann::ordered_json::object(), report, 1),
               std::invalid_argument);
}

}  // namespace
}  // namespace pavemap
