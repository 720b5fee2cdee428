#include "stereo/motion_stereo.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <memory>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <vector>

#include "core/error.h"
#include "stereo/stereo_matcher.h"
#include "synth/road_scene.h"
#include "synth/stereo_renderer.h"

namespace pavemap {
namespace {

// A down-looking camera over road point (s, d) at `height_m` above it, image y pointing
// backward along the road (so flying forward moves the camera along its -y axis, as on the
// benchmark flights) and image x to the right of the road.
Rigid3d CameraOverRoad(const RoadScene& scene, double s, double d, double height_m) {
  const Eigen::Vector2d xy = scene.EnuFromRoadCoordinates(s, d);
  const Eigen::Vector2d ahead = scene.EnuFromRoadCoordinates(s + 0.5, d) - xy;
  const Eigen::Vector3d forward(ahead.x() / ahead.norm(), ahead.y() / ahead.norm(), 0.0);
  const Eigen::Vector3d down(0, 0, -1);
  const Eigen::Vector3d y_axis = -forward;
  const Eigen::Vector3d x_axis = y_axis.cross(down);
  Eigen::Matrix3d world_from_cam;
  world_from_cam << x_axis, y_axis, down;
  RoadCoordinates rc = scene.Coordinates(xy.x(), xy.y());
  const double ground = scene.BaseHeight(rc);
  return Rigid3d(Eigen::Quaterniond(world_from_cam), Eigen::Vector3d(xy.x(), xy.y(), ground + height_m));
}

// A rendered world: procedural asphalt with dense potholes over s in [0, 40] m.
class MotionStereoWorld : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    RoadSceneOptions options;
    options.potholes_per_100m = 40.0;
    options.cracks_per_100m = 0.0;
    options.patches_per_100m = 0.0;
    options.kerb_fraction = 0.0;
    options.lane_markings = false;
    options.texture_prefilter_m = 0.006;
    options.raster_half_width_m = 6.0;
    scene_ = std::make_unique<RoadScene>(options, 21, 0.0, 40.0);
    CameraEffectsOptions effects;
    renderer_ = std::make_unique<StereoRenderer>(scene_.get(), rig_, effects, 21);
  }
  static void TearDownTestSuite() {
    renderer_.reset();
    scene_.reset();
  }

  // The pothole deeper than 3 cm nearest to s = 20 m.
  static const Pothole& DeepPothole() {
    const Pothole* best = nullptr;
    for (const Pothole& p : scene_->potholes()) {
      if (p.depth_m < 0.03 || std::abs(p.d_m) > 2.0) continue;
      if (best == nullptr || std::abs(p.s_m - 20.0) < std::abs(best->s_m - 20.0)) best = &p;
    }
    EXPECT_NE(best, nullptr);
    return *best;
  }

  static void Render(int index, const Rigid3d& world_from_cam, cv::Mat* left, cv::Mat* right,
                     cv::Mat* disparity) {
    renderer_->RenderFrame(index, 0.0, [&](double) { return world_from_cam; }, left, right,
                           disparity);
  }

  static StereoRig rig_;
  static std::unique_ptr<RoadScene> scene_;
  static std::unique_ptr<StereoRenderer> renderer_;
};

StereoRig MotionStereoWorld::rig_;
std::unique_ptr<RoadScene> MotionStereoWorld::scene_;
std::unique_ptr<StereoRenderer> MotionStereoWorld::renderer_;

struct DepthErrors {
  double rms_m = 0.0;
  double mean_m = 0.0;
  long count = 0;
};

DepthErrors Errors(const cv::Mat& depth, const cv::Mat& true_depth, const cv::Mat& mask) {
  DepthErrors e;
  double sum = 0.0, sum2 = 0.0;
  for (int v = 0; v < depth.rows; ++v) {
    for (int u = 0; u < depth.cols; ++u) {
      const float z = depth.at<float>(v, u), t = true_depth.at<float>(v, u);
      if (!(z > 0.f) || !(t > 0.f) || (!mask.empty() && !mask.at<uint8_t>(v, u))) continue;
      const double err = z - t;
      sum += err;
      sum2 += err * err;
      ++e.count;
    }
  }
  if (e.count > 0) {
    e.mean_m = sum / e.count;
    e.rms_m = std::sqrt(sum2 / e.count);
  }
  return e;
}

cv::Mat TrueDepth(const cv::Mat& disparity, const StereoRig& rig) {
  cv::Mat depth = cv::Mat::zeros(disparity.size(), CV_32F);
  for (int v = 0; v < disparity.rows; ++v) {
    for (int u = 0; u < disparity.cols; ++u) {
      const float d = disparity.at<float>(v, u);
      if (d > 0.f) depth.at<float>(v, u) = static_cast<float>(rig.fx * rig.baseline_m / d);
    }
  }
  return depth;
}

// Keyframes every 0.3 m along the camera's -y axis (forward on a benchmark flight).
std::vector<Rigid3d> StraightKeyframes(int count, const Eigen::Vector3d& step_in_cam) {
  std::vector<Rigid3d> poses;
  Eigen::Matrix3d world_from_cam;
  world_from_cam << 1, 0, 0, 0, -1, 0, 0, 0, -1;
  const Eigen::Quaterniond rotation(world_from_cam);
  for (int i = 0; i < count; ++i) {
    poses.emplace_back(rotation, Eigen::Vector3d(0, 0, 4) + i * (rotation * step_in_cam));
  }
  return poses;
}

TEST(ChooseMotionStereoPartner, TargetsTheBaselineRatioLaterKeyframesFirst) {
  MotionStereoOptions options;  // target 0.15 z, [0.05, 0.3] z
  const std::vector<Rigid3d> poses = StraightKeyframes(10, Eigen::Vector3d(0, -0.3, 0));
  // z = 4 m: target 0.6 m = two keyframes ahead.
  EXPECT_EQ(ChooseMotionStereoPartner(poses, 3, 4.0, options), 5);
  // z = 8 m: 1.2 m = four ahead (at most 2.4 m).
  EXPECT_EQ(ChooseMotionStereoPartner(poses, 0, 8.0, options), 4);
  // Near the end no later keyframe fits: an earlier one.
  EXPECT_EQ(ChooseMotionStereoPartner(poses, 9, 4.0, options), 7);
  // One keyframe before the end the next one is still in range (0.3 m): taking it keeps the
  // pairs distinct (keyframe 6 pairs with 8 already).
  EXPECT_EQ(ChooseMotionStereoPartner(poses, 8, 4.0, options), 9);
  // Too low for any pair (0.3 m > 0.3 * 0.9 m).
  EXPECT_EQ(ChooseMotionStereoPartner(poses, 3, 0.9, options), -1);
  EXPECT_EQ(ChooseMotionStereoPartner(poses, 3, 0.0, options), -1);
  EXPECT_EQ(ChooseMotionStereoPartner(poses, 10, 4.0, options), -1);
  // Motion along the optical axis: no partner.
  const std::vector<Rigid3d> climbing = StraightKeyframes(10, Eigen::Vector3d(0, -0.1, 0.3));
  EXPECT_EQ(ChooseMotionStereoPartner(climbing, 3, 4.0, options), -1);
  options.max_axial_fraction = 1.0;
  EXPECT_EQ(ChooseMotionStereoPartner(climbing, 3, 4.0, options), 5);
}

TEST(CombineRigAndMotionDepth, InverseVarianceWhereTheyAgreeAndThePolicyWhereNot) {
  // Pixels: agree, conflict, motion only, rig only, neither.
  cv::Mat rig = (cv::Mat_<float>(1, 5) << 4.0f, 4.0f, 0.f, 4.0f, 0.f);
  cv::Mat rig_confidence = (cv::Mat_<float>(1, 5) << 0.5f, 0.5f, 0.f, 0.8f, 0.f);
  const double rig_scale = 0.1 / 16.0;  // sigma 10 cm at 4 m
  MotionStereoDepth motion;
  motion.depth_m = (cv::Mat_<float>(1, 5) << 4.1f, 5.0f, 3.9f, 0.f, 0.f);
  motion.depth_sigma_m = (cv::Mat_<float>(1, 5) << 0.02f, 0.02f, 0.02f, 0.f, 0.f);
  motion.confidence = (cv::Mat_<float>(1, 5) << 0.9f, 0.9f, 0.7f, 0.f, 0.f);
  MotionStereoOptions options;
  options.keep_rig_only = true;
  CombinedDepth out = CombineRigAndMotionDepth(rig, rig_confidence, rig_scale, motion, options);
  const double w_rig = 1.0 / (0.1 * 0.1), w_motion = 1.0 / (0.02 * 0.02);
  EXPECT_NEAR(out.depth_m.at<float>(0), (w_rig * 4.0 + w_motion * 4.1) / (w_rig + w_motion), 1e-5);
  EXPECT_NEAR(out.depth_sigma_m.at<float>(0), 1.0 / std::sqrt(w_rig + w_motion), 1e-6);
  EXPECT_FLOAT_EQ(out.confidence.at<float>(0), 0.9f);
  EXPECT_EQ(out.depth_m.at<float>(1), 0.f);  // 1 m apart: dropped
  EXPECT_FLOAT_EQ(out.depth_m.at<float>(2), 3.9f);
  EXPECT_FLOAT_EQ(out.depth_sigma_m.at<float>(2), 0.02f);
  EXPECT_FLOAT_EQ(out.depth_m.at<float>(3), 4.0f);
  EXPECT_NEAR(out.depth_sigma_m.at<float>(3), 0.1, 1e-6);
  EXPECT_FLOAT_EQ(out.confidence.at<float>(3), 0.8f);
  EXPECT_EQ(out.depth_m.at<float>(4), 0.f);
  EXPECT_EQ(out.stats.agree, 1);
  EXPECT_EQ(out.stats.conflict, 1);
  EXPECT_EQ(out.stats.motion_only, 1);
  EXPECT_EQ(out.stats.rig_only, 1);

  options.conflict = DepthConflictPolicy::kRig;
  options.keep_rig_only = false;
  out = CombineRigAndMotionDepth(rig, rig_confidence, rig_scale, motion, options);
  EXPECT_FLOAT_EQ(out.depth_m.at<float>(1), 4.0f);
  EXPECT_EQ(out.depth_m.at<float>(3), 0.f);
  options.conflict = DepthConflictPolicy::kMotion;
  out = CombineRigAndMotionDepth(rig, rig_confidence, rig_scale, motion, options);
  EXPECT_FLOAT_EQ(out.depth_m.at<float>(1), 5.0f);
  // A wider agreement band makes the conflict an average.
  options.agreement_sigmas = 20.0;
  out = CombineRigAndMotionDepth(rig, rig_confidence, rig_scale, motion, options);
  EXPECT_EQ(out.stats.conflict, 0);
  EXPECT_GT(out.depth_m.at<float>(1), 4.9f);
}

TEST(MotionStereoOptions, JsonRoundTripAndErrors) {
  MotionStereoOptions options;
  options.enabled = false;
  options.target_baseline_ratio = 0.2;
  options.downsample = 2;
  options.conflict = DepthConflictPolicy::kRig;
  const nlohmann::json j = MotionStereoOptionsToJson(options);
  MotionStereoOptions back;
  MotionStereoOptionsFromJson(j, "test", &back);
  EXPECT_EQ(nlohmann::json(MotionStereoOptionsToJson(back)), j);
  EXPECT_EQ(back.conflict, DepthConflictPolicy::kRig);
  EXPECT_THROW(MotionStereoOptionsFromJson(nlohmann::json{{"baseline", 1.0}}, "test", &back),
               InputError);
  EXPECT_THROW(MotionStereoOptionsFromJson(nlohmann::json{{"conflict", "average"}}, "test", &back),
               InputError);
  options = MotionStereoOptions();
  options.Check();
  options.downsample = 3;
  EXPECT_THROW(options.Check(), std::invalid_argument);
  options = MotionStereoOptions();
  options.target_baseline_ratio = 0.4;  // above max_baseline_ratio
  EXPECT_THROW(options.Check(), std::invalid_argument);
}

TEST(DepthQuantiles, IgnoresPixelNoiseAndInvalidPixels) {
  // A tilted plane from 4 to 5 m across the image with 0.3 m of pixel noise and a hole.
  cv::Mat depth(200, 300, CV_32F);
  cv::RNG rng(5);
  for (int v = 0; v < depth.rows; ++v) {
    for (int u = 0; u < depth.cols; ++u) {
      depth.at<float>(v, u) = static_cast<float>(4.0 + u / 299.0 + rng.gaussian(0.3));
    }
  }
  depth(cv::Rect(0, 0, 100, 100)).setTo(0.f);
  double low = 0, median = 0, high = 0;
  ASSERT_TRUE(DepthQuantiles(depth, 0.01, &low, &median, &high));
  EXPECT_NEAR(low, 4.0, 0.06);
  EXPECT_NEAR(high, 5.0, 0.06);
  EXPECT_NEAR(median, 4.6, 0.06);  // the hole removes a third of the near half
  EXPECT_FALSE(DepthQuantiles(cv::Mat::zeros(200, 300, CV_32F), 0.01, &low, &median, &high));
}

TEST_F(MotionStereoWorld, WideBaselineBeatsTheRigAtFiveMetresInEveryDirection) {
  const Pothole& pothole = DeepPothole();
  const double height = 5.0;
  const Rigid3d world_from_cam = CameraOverRoad(*scene_, pothole.s_m, pothole.d_m, height);
  cv::Mat left, right, disparity;
  Render(0, world_from_cam, &left, &right, &disparity);
  const cv::Mat true_depth = TrueDepth(disparity, rig_);

  const StereoOptions stereo_options;
  const StereoMatcher matcher(rig_, stereo_options);
  StereoOutputs outputs;
  outputs.depth = true;
  outputs.plane = false;
  const FrameStereo rig_stereo = matcher.Compute(left, right, outputs);
  ASSERT_TRUE(rig_stereo.ok);
  const DepthErrors rig_errors = Errors(rig_stereo.depth, true_depth, cv::Mat());

  MotionStereoOptions options;
  const double baseline = options.target_baseline_ratio * height;
  // Forward (-y, a vertical rectified pair), backward (mirrored), right and left (horizontal).
  const std::vector<Eigen::Vector3d> moves = {
      {0, -baseline, 0}, {0, baseline, 0}, {baseline, 0, 0}, {-baseline, 0, 0}};
  for (size_t i = 0; i < moves.size(); ++i) {
    SCOPED_TRACE("move " + std::to_string(i));
    // A few tenths of a degree of relative rotation, as between keyframes of a flight.
    const Eigen::Quaterniond turn(Eigen::AngleAxisd(0.004, Eigen::Vector3d(0.3, -0.5, 0.8).normalized()));
    const Rigid3d world_from_partner(world_from_cam.rotation * turn, world_from_cam * moves[i]);
    cv::Mat partner;
    Render(static_cast<int>(i) + 1, world_from_partner, &partner, nullptr, nullptr);
    const Rigid3d partner_from_cam = world_from_partner.Inverse() * world_from_cam;
    const MotionStereoDepth m = ComputeMotionStereo(left, partner, partner_from_cam, rig_,
                                                    0.8 * height, 1.25 * height, options,
                                                    stereo_options);
    ASSERT_TRUE(m.ok) << m.failure;
    EXPECT_EQ(m.vertical, i < 2);
    EXPECT_NEAR(m.baseline_m, baseline, 1e-9);
    // The overlap along y is 1 - 0.15 / (449 / 425) = 86 %, along x 92 %; SGBM loses the
    // search range's width on top.
    EXPECT_GT(m.valid_ratio, i < 2 ? 0.6 : 0.7);
    const DepthErrors errors = Errors(m.depth_m, true_depth, cv::Mat());
    // sigma_z = z^2 sigma_d / (f B): 15x smaller than the rig's for B = 0.75 m vs 5 cm.
    EXPECT_LT(errors.rms_m, rig_errors.rms_m / 4.0)
        << "motion " << errors.rms_m << " rig " << rig_errors.rms_m;
    EXPECT_LT(std::abs(errors.mean_m), 0.005);
    // The sigma it reports is the one of its baseline.
    const float z = m.depth_m.at<float>(rig_.height / 2, rig_.width / 2);
    ASSERT_GT(z, 0.f);
    EXPECT_NEAR(m.depth_sigma_m.at<float>(rig_.height / 2, rig_.width / 2),
                z * z * options.disparity_sigma_px / (rig_.fx * baseline), 0.02 * z * z / (rig_.fx * baseline));
  }
}

}  // namespace
}  // namespace pavemap
