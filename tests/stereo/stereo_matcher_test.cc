#include "stereo/stereo_matcher.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <opencv2/imgproc.hpp>

#include "stereo/plane_pair_renderer.h"

namespace pavemap {
namespace {

using testing::AngleDeg;
using testing::RenderPlanePair;
using testing::TiltedNormal;

double Median(std::vector<double> values) {
  if (values.empty()) return -1.0;
  std::nth_element(values.begin(), values.begin() + values.size() / 2, values.end());
  return values[values.size() / 2];
}

class StereoMatcherTest : public ::testing::Test {
 protected:
  // One tilted plane at 3 m for the whole suite (rendering takes a fraction of a second).
  static void SetUpTestSuite() {
    pair_ = new testing::PlanePair(RenderPlanePair(StereoRig(), kNormal(), 3.0, 3));
  }
  static void TearDownTestSuite() { delete pair_; }
  static Eigen::Vector3d kNormal() { return TiltedNormal(12.0, -8.0); }
  static testing::PlanePair* pair_;
};
testing::PlanePair* StereoMatcherTest::pair_ = nullptr;

TEST_F(StereoMatcherTest, DisparityRangeFollowsDepthRange) {
  StereoOptions options;
  options.min_depth_m = 2.0;
  options.max_depth_m = 10.0;
  const StereoMatcher matcher(StereoRig(), options);
  // fx*b = 21.25: 2 m -> 10.6 px, 10 m -> 2.1 px.
  EXPECT_LE(matcher.min_disparity(), 2);
  EXPECT_GE(matcher.min_disparity() + matcher.num_disparities(), 11);
  EXPECT_EQ(matcher.num_disparities(), 16);
  options.num_disparities = 64;
  options.min_disparity = 80;
  const StereoMatcher explicit_range(StereoRig(), options);
  EXPECT_EQ(explicit_range.min_disparity(), 80);
  EXPECT_EQ(explicit_range.num_disparities(), 64);
}

// Disparity of a rendered plane against its closed-form truth.
TEST_F(StereoMatcherTest, DisparityMatchesTruthOnTexturedPlane) {
  const StereoMatcher matcher{StereoRig(), StereoOptions()};
  const FrameStereo stereo = matcher.Compute(pair_->left, pair_->right);
  ASSERT_TRUE(stereo.ok) << stereo.failure;
  ASSERT_EQ(stereo.disparity.type(), CV_32FC1);
  std::vector<double> errors;
  int bad = 0;
  for (int v = 0; v < stereo.disparity.rows; ++v) {
    for (int u = 0; u < stereo.disparity.cols; ++u) {
      const float d = stereo.disparity.at<float>(v, u);
      if (d <= 0.0f) continue;
      const double error = std::abs(d - pair_->true_disparity.at<float>(v, u));
      errors.push_back(error);
      if (error > 1.0) ++bad;
    }
  }
  EXPECT_GT(stereo.valid_ratio, 0.85);
  EXPECT_LT(Median(errors), 0.06);  // after the sub-pixel refinement (0.15 without)
  EXPECT_LT(static_cast<double>(bad) / errors.size(), 0.01);
  // Confidence is in [0, 1], zero exactly where the disparity is invalid.
  double min_value = 0.0, max_value = 0.0;
  cv::minMaxLoc(stereo.confidence, &min_value, &max_value);
  EXPECT_GE(min_value, 0.0);
  EXPECT_LE(max_value, 1.0);
  EXPECT_EQ(cv::countNonZero((stereo.disparity <= 0.0f) & (stereo.confidence > 0.0f)), 0);
  EXPECT_GT(cv::mean(stereo.confidence, stereo.disparity > 0.0f)[0], 0.5);
}

TEST_F(StereoMatcherTest, NormalMapOfTiltedPlane) {
  StereoOutputs outputs;
  outputs.normals = true;
  outputs.depth = true;
  outputs.points = true;
  const StereoMatcher matcher{StereoRig(), StereoOptions()};
  const FrameStereo stereo = matcher.Compute(pair_->left, pair_->right, outputs);
  ASSERT_TRUE(stereo.ok);
  ASSERT_EQ(stereo.normals.type(), CV_32FC3);
  std::vector<double> angles;
  for (int v = 0; v < stereo.normals.rows; ++v) {
    for (int u = 0; u < stereo.normals.cols; ++u) {
      const cv::Vec3f n = stereo.normals.at<cv::Vec3f>(v, u);
      if (n == cv::Vec3f(0, 0, 0)) continue;
      ASSERT_NEAR(cv::norm(n), 1.0, 1e-4);
      angles.push_back(AngleDeg(Eigen::Vector3d(n[0], n[1], n[2]), kNormal()));
    }
  }
  EXPECT_GT(angles.size(), 0.8 * stereo.normals.total());
  // A 31x31 window at 7 px disparity: per-pixel normals within a few degrees.
  EXPECT_LT(Median(angles), 4.0);
  // Depth and points agree with the disparity, and points lie on the plane.
  const int u = 400, v = 200;
  const float d = stereo.disparity.at<float>(v, u);
  ASSERT_GT(d, 0.0f);
  EXPECT_NEAR(stereo.depth.at<float>(v, u), StereoRig().DepthFromDisparity(d), 1e-4);
  const cv::Vec3f p = stereo.points.at<cv::Vec3f>(v, u);
  EXPECT_NEAR(kNormal().dot(Eigen::Vector3d(p[0], p[1], p[2])) + 3.0, 0.0, 0.1);
}

// The per-frame ground normal: fast path (half resolution + photometric refinement) and the
// full-resolution fit, both against the true normal; the target is < 0.5 degrees at 3 m.
TEST_F(StereoMatcherTest, GroundPlaneRecoversTrueNormal) {
  const StereoMatcher matcher{StereoRig(), StereoOptions()};
  const GroundPlane fast = matcher.ComputeGroundPlane(pair_->left, pair_->right);
  ASSERT_TRUE(fast.valid) << fast.invalid_reason;
  EXPECT_LT(AngleDeg(fast.normal_in_cam, kNormal()), 0.5);
  EXPECT_NEAR(fast.distance_m, 3.0, 0.03);
  EXPECT_GT(fast.inlier_ratio, 0.9);

  const FrameStereo full = matcher.Compute(pair_->left, pair_->right);
  ASSERT_TRUE(full.plane.valid) << full.plane.invalid_reason;
  EXPECT_LT(AngleDeg(full.plane.normal_in_cam, kNormal()), 0.5);
}

// The sparse seed's row-search matches against the closed-form disparity: nearly every grid
// point of a textured plane is matched, to a fraction of a pixel.
TEST_F(StereoMatcherTest, SparseRowMatchesFollowTrueDisparity) {
  const StereoMatcher matcher{StereoRig(), StereoOptions()};
  int grid_points = 0;
  const std::vector<DisparitySample> samples =
      SparseRowMatches(pair_->left, pair_->right, matcher.min_disparity(),
                       matcher.num_disparities(), 16, 3, 0.8, &grid_points);
  // Grid points at 8, 24, ... in both directions.
  EXPECT_EQ(grid_points, ((StereoRig().width - 8 + 15) / 16) * ((StereoRig().height - 8 + 15) / 16));
  ASSERT_GT(samples.size(), 0.8 * grid_points);
  std::vector<double> errors;
  for (const DisparitySample& s : samples) {
    EXPECT_EQ(static_cast<int>(s.u) % 16, 8);
    EXPECT_EQ(static_cast<int>(s.v) % 16, 8);
    errors.push_back(std::abs(s.disparity - pair_->true_disparity.at<float>(s.v, s.u)));
  }
  EXPECT_LT(Median(errors), 0.15);
  EXPECT_LT(*std::max_element(errors.begin(), errors.end()), 1.0);
  // A pair that is not a stereo pair (right = another texture) gives few distinct matches.
  const testing::PlanePair other = RenderPlanePair(StereoRig(), kNormal(), 3.0, 11);
  const std::vector<DisparitySample> wrong =
      SparseRowMatches(pair_->left, other.right, matcher.min_disparity(),
                       matcher.num_disparities(), 16, 3, 0.8, nullptr);
  EXPECT_LT(wrong.size(), 0.1 * grid_points);
}

// The sparse seed (default) and the dense SGBM seed both reach the true normal; a sparse seed
// that finds nothing falls back to the dense path and gives exactly its plane.
TEST_F(StereoMatcherTest, SparseSeedMatchesDenseSeedAndFallsBack) {
  StereoOptions dense_options;
  dense_options.plane_seed = PlaneSeed::kSgbm;
  const GroundPlane sparse =
      StereoMatcher(StereoRig(), StereoOptions()).ComputeGroundPlane(pair_->left, pair_->right);
  const GroundPlane dense =
      StereoMatcher(StereoRig(), dense_options).ComputeGroundPlane(pair_->left, pair_->right);
  ASSERT_TRUE(sparse.valid) << sparse.invalid_reason;
  ASSERT_TRUE(dense.valid) << dense.invalid_reason;
  EXPECT_EQ(sparse.seed, PlaneSeed::kSparse);
  EXPECT_EQ(dense.seed, PlaneSeed::kSgbm);
  EXPECT_LT(AngleDeg(sparse.normal_in_cam, kNormal()), 0.2);
  EXPECT_LT(AngleDeg(dense.normal_in_cam, kNormal()), 0.2);
  EXPECT_NEAR(sparse.distance_m, 3.0, 0.01);
  EXPECT_GT(sparse.inlier_ratio, 0.9);

  StereoOptions impossible;  // no ZNCC score reaches 1: no sparse samples
  impossible.plane_seed_min_score = 1.0;
  const GroundPlane fallback =
      StereoMatcher(StereoRig(), impossible).ComputeGroundPlane(pair_->left, pair_->right);
  ASSERT_TRUE(fallback.valid);
  EXPECT_EQ(fallback.seed, PlaneSeed::kSgbm);
  EXPECT_EQ(fallback.normal_in_cam, dense.normal_in_cam);
  EXPECT_EQ(fallback.distance_m, dense.distance_m);
}

TEST_F(StereoMatcherTest, ColorInputGivesSameDisparityAsGray) {
  const StereoMatcher matcher{StereoRig(), StereoOptions()};
  cv::Mat left_color, right_color;
  cv::cvtColor(pair_->left, left_color, cv::COLOR_GRAY2BGR);
  cv::cvtColor(pair_->right, right_color, cv::COLOR_GRAY2BGR);
  const cv::Mat gray = matcher.ComputeDisparity(pair_->left, pair_->right);
  const FrameStereo color = matcher.Compute(left_color, right_color);
  ASSERT_TRUE(color.ok);
  EXPECT_EQ(cv::norm(gray, color.disparity, cv::NORM_INF), 0.0);
}

// Bad frames: never an exception, an invalid plane with the reason.
// What the footprint holds besides the carriageway at 4–7 m: a 12 cm raised verge over the
// right quarter of the image, 5 m below the camera. It is 0.1 px of disparity there, inside the
// sparse seed's 1 px threshold, and tilts the plane of all pixels; the off-plane cell test
// drops it. On the plane alone the test changes the normal by next to nothing.
TEST(StereoMatcherOffPlaneTest, RaisedVergeBesideTheRoadDoesNotTiltTheGroundNormal) {
  const StereoRig rig;
  const Eigen::Vector3d normal = TiltedNormal(5.0, 0.0);
  testing::RaisedStrip verge;
  verge.from_x_m = 2.4;
  verge.height_m = 0.12;
  StereoOptions without_test;
  without_test.plane_off_plane_max_sigma = 0.0;
  double plane_only_distance_m = 0.0;  // the fit's own distance on the plane without verge
  for (const double height : {0.0, verge.height_m}) {
    testing::RaisedStrip strip = verge;
    strip.height_m = height;
    const testing::PlanePair pair = RenderPlanePair(rig, normal, 5.0, 5, 1.0, strip);
    const GroundPlane all = StereoMatcher(rig, without_test).ComputeGroundPlane(pair.left, pair.right);
    const GroundPlane road = StereoMatcher(rig, StereoOptions()).ComputeGroundPlane(pair.left, pair.right);
    ASSERT_TRUE(all.valid) << all.invalid_reason;
    ASSERT_TRUE(road.valid) << road.invalid_reason;
    EXPECT_EQ(road.seed, PlaneSeed::kSparse);
    const double error_all = AngleDeg(all.normal_in_cam, normal);
    const double error_road = AngleDeg(road.normal_in_cam, normal);
    std::printf("verge %.2f m: normal error %.3f deg (all pixels), %.3f deg (off-plane test); "
                "distance %.4f / %.4f m\n",
                height, error_all, error_road, all.distance_m, road.distance_m);
    EXPECT_LT(error_road, 0.1) << "verge " << height;
    if (height > 0.0) {
      EXPECT_GT(error_all, 0.3);
      // The verge pulls the plane of all pixels 3 cm up; the road's plane stays where the
      // fit puts the plane without a verge.
      EXPECT_GT(std::abs(all.distance_m - plane_only_distance_m), 0.02);
      EXPECT_NEAR(road.distance_m, plane_only_distance_m, 0.005);
    } else {
      EXPECT_LT(std::abs(error_road - error_all), 0.05);
      EXPECT_NEAR(road.distance_m, 5.0, 0.02);
      plane_only_distance_m = road.distance_m;
    }
  }
}

// Sub-pixel bias of the photometric plane fit. An interpolator shifts each texture component by
// slightly more or less than asked, by an amount that depends on the fractional part of the
// shift (bilinear: up to 0.05 px at a 4 px wavelength), so aligning the integer-sampled left
// image with the interpolated right one biases each pixel's disparity by a periodic function
// of its fractional part (pixel locking). Under a 10 degree pitch the disparity runs
// through a fraction of a pixel from the top of the image to the bottom, and the bias, a few
// hundredths of a pixel, tilts the fitted plane about the baseline by an amount that changes
// with the height; at 5-6 m a 0.01 px change over the image is 0.15 degrees. Over one whole
// period of the disparity at the principal point the error stays small at every phase.
TEST(StereoMatcherSubpixelTest, GroundNormalIsUnbiasedAtEveryFractionalDisparity) {
  const StereoRig rig;
  const Eigen::Vector3d normal = TiltedNormal(10.0, 0.0);
  const double disparity_at_5m = rig.fx * rig.baseline_m / 5.0;  // at the principal point
  double worst_deg = 0.0, sum_deg = 0.0;
  constexpr int kPhases = 8;
  for (int phase = 0; phase < kPhases; ++phase) {
    // Distances whose principal-point disparity steps through one pixel in eighths.
    const double distance = rig.fx * rig.baseline_m / (disparity_at_5m - phase / double(kPhases));
    const testing::PlanePair pair = RenderPlanePair(rig, normal, distance, 11 + phase, 1.0);
    const GroundPlane plane = StereoMatcher(rig, StereoOptions()).ComputeGroundPlane(pair.left, pair.right);
    ASSERT_TRUE(plane.valid) << plane.invalid_reason;
    // The error's component about the baseline (camera x): the pitch of the plane.
    const double pitch_error_deg =
        (std::atan2(plane.normal_in_cam.y(), -plane.normal_in_cam.z()) -
         std::atan2(normal.y(), -normal.z())) * 180.0 / M_PI;
    std::printf("distance %.3f m (disparity %.3f px): pitch error %+.4f deg, total %.4f deg\n",
                distance, rig.fx * rig.baseline_m / distance, pitch_error_deg,
                AngleDeg(plane.normal_in_cam, normal));
    worst_deg = std::max(worst_deg, std::abs(pitch_error_deg));
    sum_deg += pitch_error_deg;
  }
  std::printf("worst %.4f deg, mean %+.4f deg\n", worst_deg, sum_deg / kPhases);
  EXPECT_LT(worst_deg, 0.05);
}

TEST(StereoMatcherInvalidTest, BadFramesGiveInvalidPlane) {
  const StereoMatcher matcher{StereoRig(), StereoOptions()};
  const cv::Mat good(449, 824, CV_8UC1, cv::Scalar(100));
  const cv::Mat small(100, 100, CV_8UC1, cv::Scalar(100));
  const cv::Mat wide(449, 824, CV_16UC1, cv::Scalar(100));

  const FrameStereo empty = matcher.Compute(cv::Mat(), good);
  EXPECT_FALSE(empty.ok);
  EXPECT_FALSE(empty.plane.valid);
  EXPECT_NE(empty.failure.find("empty"), std::string::npos);

  const FrameStereo mismatch = matcher.Compute(good, small);
  EXPECT_FALSE(mismatch.ok);
  EXPECT_NE(mismatch.failure.find("differ in size"), std::string::npos);

  const GroundPlane wrong_size = matcher.ComputeGroundPlane(small, small);
  EXPECT_FALSE(wrong_size.valid);
  EXPECT_NE(wrong_size.invalid_reason.find("calibration"), std::string::npos);

  EXPECT_FALSE(matcher.Compute(wide, wide).ok);
  EXPECT_FALSE(matcher.CheckPair(wide, wide).empty());

  // A textureless pair can be matched but yields no ground plane.
  const GroundPlane flat = matcher.ComputeGroundPlane(good, good);
  EXPECT_FALSE(flat.valid);
  EXPECT_FALSE(flat.invalid_reason.empty());
}

TEST(StereoMatcherInvalidTest, BadOptionsAreRejected) {
  StereoOptions options;
  options.block_size = 4;
  EXPECT_THROW(StereoMatcher(StereoRig{}, options), std::invalid_argument);
  options = StereoOptions();
  options.num_disparities = 20;
  EXPECT_THROW(options.Check(), std::invalid_argument);
  options = StereoOptions();
  options.min_depth_m = 5.0;
  options.max_depth_m = 4.0;
  EXPECT_THROW(options.Check(), std::invalid_argument);
}

}  // namespace
}  // namespace pavemap
