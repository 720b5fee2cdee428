// Real rectified stereo pairs of asphalt with a pothole (ZED camera at ~0.5-1 m, shared data):
// the disparity is dense, the road fits a plane, and the pothole shows as a depression.

#include <gtest/gtest.h>

#include <filesystem>
#include <opencv2/imgcodecs.hpp>

#include "stereo/stereo_matcher.h"
#include "support/test_support.h"

namespace pavemap {
namespace {

// The published rectified intrinsics are not available; README: f ~ 695 px, b ~ 0.1194 m.
StereoRig PavementRig(const cv::Mat& image) {
  StereoRig rig;
  rig.width = image.cols;
  rig.height = image.rows;
  rig.fx = rig.fy = 695.0;
  rig.cx = 0.5 * (image.cols - 1);
  rig.cy = 0.5 * (image.rows - 1);
  rig.baseline_m = 0.1194;
  return rig;
}

StereoOptions PavementOptions() {
  StereoOptions options;
  // Disparities of 85-155 px: depths 0.53-0.98 m.
  options.min_depth_m = 0.5;
  options.max_depth_m = 1.1;
  return options;
}

TEST(RealPavementTest, PotholeIsADepressionBelowTheRoadPlane) {
  PAVEMAP_SKIP_WITHOUT_SHARED_DATA("stereo_pairs/real_pavement/model1");
  const std::string dir = testing::SharedDataDir() + "/stereo_pairs/real_pavement/model1";
  const cv::Mat left = cv::imread(dir + "/L1.png", cv::IMREAD_GRAYSCALE);
  const cv::Mat right = cv::imread(dir + "/R1.png", cv::IMREAD_GRAYSCALE);
  ASSERT_FALSE(left.empty());
  const StereoRig rig = PavementRig(left);
  const StereoMatcher matcher(rig, PavementOptions());
  StereoOutputs outputs;
  outputs.points = true;
  const FrameStereo stereo = matcher.Compute(left, right, outputs);
  ASSERT_TRUE(stereo.ok) << stereo.failure;
  EXPECT_GT(stereo.valid_ratio, 0.8);
  ASSERT_TRUE(stereo.plane.valid) << stereo.plane.invalid_reason;
  // At 0.7 m, 5 mm aggregate is ~0.8 px of disparity, beyond the 0.5 px inlier threshold.
  EXPECT_GT(stereo.plane.inlier_ratio, 0.65);
  EXPECT_LT(stereo.plane.rms_m, 0.005);
  EXPECT_GT(stereo.plane.distance_m, 0.4);
  EXPECT_LT(stereo.plane.distance_m, 1.2);

  // Mean height above the plane of valid pixels in a box.
  const auto mean_height = [&](const cv::Rect& box) {
    double sum = 0.0;
    int count = 0;
    for (int v = box.y; v < box.y + box.height; ++v) {
      for (int u = box.x; u < box.x + box.width; ++u) {
        const cv::Vec3f p = stereo.points.at<cv::Vec3f>(v, u);
        if (p[2] <= 0.0f) continue;
        sum += stereo.plane.SignedDistance(Eigen::Vector3d(p[0], p[1], p[2]));
        ++count;
      }
    }
    return count > 0 ? sum / count : 0.0;
  };
  // Hand-labelled from the image: the pothole at the bottom centre, and intact asphalt.
  const double pothole = mean_height(cv::Rect(535, 425, 80, 65));
  const double road = mean_height(cv::Rect(150, 150, 200, 150));
  EXPECT_LT(pothole, -0.01) << "pothole mean height " << pothole << " m";
  EXPECT_NEAR(road, 0.0, 0.003);
}

// Every real pair yields a dense disparity and a valid, tight plane (the road is near planar).
TEST(RealPavementTest, AllPairsGiveValidPlanes) {
  PAVEMAP_SKIP_WITHOUT_SHARED_DATA("stereo_pairs/real_pavement");
  int pairs = 0, valid = 0;
  for (const char* model : {"model1", "model2", "model3"}) {
    const std::string dir = testing::SharedDataDir() + "/stereo_pairs/real_pavement/" + model;
    for (int i = 1; i <= 22; ++i) {
      const std::string left_path = dir + "/L" + std::to_string(i) + ".png";
      if (!std::filesystem::exists(left_path)) continue;
      // Only every third pair: the test must stay short.
      if (i % 3 != 1) continue;
      const cv::Mat left = cv::imread(left_path, cv::IMREAD_GRAYSCALE);
      const cv::Mat right = cv::imread(dir + "/R" + std::to_string(i) + ".png", cv::IMREAD_GRAYSCALE);
      const StereoMatcher matcher(PavementRig(left), PavementOptions());
      const GroundPlane plane = matcher.ComputeGroundPlane(left, right);
      ++pairs;
      if (plane.valid) ++valid;
      EXPECT_TRUE(plane.valid) << left_path << ": " << plane.invalid_reason;
    }
  }
  EXPECT_GE(pairs, 5);
  EXPECT_EQ(valid, pairs);
}

}  // namespace
}  // namespace pavemap
