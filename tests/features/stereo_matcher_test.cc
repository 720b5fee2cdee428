#include "features/stereo_matcher.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <nlohmann/json.hpp>

#include "features/textured_plane_world.h"

namespace pavemap {
namespace {

struct DisparityErrors {
  int matched = 0;
  double median = 0.0;
  double p95 = 0.0;
  int wrong = 0;  // error above 1 px
};

DisparityErrors Evaluate(const FeatureSet& left, const std::vector<float>& u_right,
                         const cv::Mat& truth) {
  std::vector<double> errors;
  DisparityErrors result;
  for (int i = 0; i < left.size(); ++i) {
    if (u_right[i] < 0) continue;
    const cv::Point2f p = left.keypoints[i].pt;
    const double true_disparity = truth.at<float>(cvRound(p.y), cvRound(p.x));
    errors.push_back(std::fabs(p.x - u_right[i] - true_disparity));
  }
  result.matched = static_cast<int>(errors.size());
  if (errors.empty()) return result;
  std::sort(errors.begin(), errors.end());
  result.median = errors[errors.size() / 2];
  result.p95 = errors[errors.size() * 95 / 100];
  result.wrong = static_cast<int>(std::count_if(errors.begin(), errors.end(),
                                                [](double e) { return e > 1.0; }));
  return result;
}

class StereoMatcherTest : public ::testing::Test {
 protected:
  void SetUp() override {
    testing::TexturedPlaneWorld world(rig_, 11);
    // Tilted so that the disparity varies across the image (4.5 to 9 px).
    const Rigid3d cam_from_scene = testing::NadirCamFromScene(0.3, -0.2, 3.2, 6.0, -8.0, 20.0);
    cv::Mat left_image;
    cv::Mat right_image;
    world.Render(cam_from_scene, &left_image, &right_image);
    truth_ = world.TrueDisparity(cam_from_scene);
    OrbExtractor extractor{FeatureOptions{}};
    extractor.Extract(left_image, &left_);
    extractor.Extract(right_image, &right_);
  }
  StereoRig rig_;
  FeatureSet left_;
  FeatureSet right_;
  cv::Mat truth_;
};

TEST_F(StereoMatcherTest, SubpixelDisparityWithoutPrior) {
  std::vector<float> u_right;
  const StereoMatchStats stats =
      MatchStereo(left_, right_, cv::Mat(), rig_, StereoMatchOptions{}, &u_right);
  const DisparityErrors errors = Evaluate(left_, u_right, truth_);
  EXPECT_EQ(errors.matched, stats.accepted);
  EXPECT_GT(errors.matched, 0.5 * left_.size());
  EXPECT_LT(errors.median, 0.1);
  EXPECT_LT(errors.p95, 0.35);
  EXPECT_LT(errors.wrong, 0.01 * errors.matched + 1);
}

TEST_F(StereoMatcherTest, DisparityPriorAddsMatchesWithoutLosingAccuracy) {
  std::vector<float> without;
  const StereoMatchStats plain =
      MatchStereo(left_, right_, cv::Mat(), rig_, StereoMatchOptions{}, &without);
  // A coarse prior (rounded to 1 px, like a poor dense matcher) with holes.
  cv::Mat prior = truth_.clone();
  for (int v = 0; v < prior.rows; ++v) {
    for (int u = 0; u < prior.cols; ++u) {
      float& d = prior.at<float>(v, u);
      d = ((u / 40 + v / 40) % 5 == 0) ? 0.0f : std::round(d);
    }
  }
  std::vector<float> with;
  const StereoMatchStats guided =
      MatchStereo(left_, right_, prior, rig_, StereoMatchOptions{}, &with);
  EXPECT_GT(guided.accepted, plain.accepted);
  EXPECT_GT(guided.prior_matches, 0);
  const DisparityErrors errors = Evaluate(left_, with, truth_);
  EXPECT_LT(errors.median, 0.1);
  EXPECT_LT(errors.p95, 0.35);
}

TEST_F(StereoMatcherTest, WrongPriorRejectsRatherThanInvents) {
  // A prior 5 px off everywhere: matches must stay near the prior's window or be dropped,
  // never land at the prior.
  cv::Mat prior = truth_ + 5.0f;
  std::vector<float> u_right;
  MatchStereo(left_, right_, prior, rig_, StereoMatchOptions{}, &u_right);
  const DisparityErrors errors = Evaluate(left_, u_right, truth_);
  EXPECT_LT(errors.matched, 0.05 * left_.size());
}

// Mean signed disparity error of the level-0 matches on a level plane seen from the height
// that gives a true disparity of `disparity_px` everywhere.
double MeanSignedErrorAtDisparity(double disparity_px, bool cancel_subpixel_bias,
                                  bool gaussian_subpixel_fit) {
  const StereoRig rig;
  testing::TexturedPlaneWorld world(rig, 5);
  const double altitude_m = rig.fx * rig.baseline_m / disparity_px;
  const Rigid3d cam_from_scene = testing::NadirCamFromScene(0.1, 0.2, altitude_m);
  cv::Mat left_image;
  cv::Mat right_image;
  world.Render(cam_from_scene, &left_image, &right_image, 0.5);
  OrbExtractor extractor{FeatureOptions{}};
  FeatureSet left;
  FeatureSet right;
  extractor.Extract(left_image, &left);
  extractor.Extract(right_image, &right);
  StereoMatchOptions options;
  options.cancel_subpixel_bias = cancel_subpixel_bias;
  options.gaussian_subpixel_fit = gaussian_subpixel_fit;
  std::vector<float> u_right;
  MatchStereo(left, right, cv::Mat(), rig, options, &u_right);
  double sum = 0.0;
  int count = 0;
  for (int i = 0; i < left.size(); ++i) {
    if (u_right[i] < 0 || left.keypoints[i].octave != 0) continue;
    const double error = left.keypoints[i].pt.x - u_right[i] - disparity_px;
    if (std::fabs(error) > 0.5) continue;
    sum += error;
    ++count;
  }
  EXPECT_GT(count, 100);
  return count > 0 ? sum / count : 0.0;
}

// Mean signed errors at the fractional disparities .3 and .7 (6.3 and 6.7 px).
struct LockingErrors {
  double low = 0.0;
  double high = 0.0;
};

LockingErrors LockingErrorsOf(bool cancel_subpixel_bias, bool gaussian_subpixel_fit) {
  return {MeanSignedErrorAtDisparity(6.3, cancel_subpixel_bias, gaussian_subpixel_fit),
          MeanSignedErrorAtDisparity(6.7, cancel_subpixel_bias, gaussian_subpixel_fit)};
}

// A parabola through correlation scores pulls the estimate toward whole pixels: at a
// fractional disparity of .3 it errs low, at .7 high. Measured once for the tests below.
class StereoMatcherSubpixelBiasTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() { parabola_ = LockingErrorsOf(false, false); }

  // Both of `variant`'s errors are under `ratio` times the parabola's.
  static void ExpectSmallerPull(const char* name, const LockingErrors& variant, double ratio) {
    std::printf("mean signed error at 6.3 / 6.7 px: parabola %+.4f / %+.4f, %s %+.4f / %+.4f\n",
                parabola_.low, parabola_.high, name, variant.low, variant.high);
    EXPECT_LT(std::fabs(variant.low), ratio * std::fabs(parabola_.low)) << name;
    EXPECT_LT(std::fabs(variant.high), ratio * std::fabs(parabola_.high)) << name;
  }

  static LockingErrors parabola_;
};
LockingErrors StereoMatcherSubpixelBiasTest::parabola_;

TEST_F(StereoMatcherSubpixelBiasTest, ParabolaPullsTowardWholePixels) {
  EXPECT_LT(parabola_.low, -0.01);
  EXPECT_GT(parabola_.high, 0.01);
}

// The half-pixel-shifted second fit cancels most of the parabola's pull.
TEST_F(StereoMatcherSubpixelBiasTest, HalfPixelFitCancelsPixelLocking) {
  ExpectSmallerPull("cancelled", LockingErrorsOf(true, false), 0.4);
}

// The Gaussian fit (the default) pulls far less toward whole pixels than the parabola, on the
// same matches.
TEST_F(StereoMatcherSubpixelBiasTest, GaussianFitPullsLessTowardWholePixels) {
  ExpectSmallerPull("gaussian", LockingErrorsOf(false, true), 0.5);
  EXPECT_TRUE(StereoMatchOptions{}.gaussian_subpixel_fit);
}

// Per-feature disparity errors on a level plane without image noise: what is left is the
// sub-pixel estimator's error for each feature's texture (and the test renderer's: its
// bilinear texture lookup filters the two views differently by their sub-pixel phase), which
// every frame seeing that landmark repeats. Direct alignment (smoothed alike, spline-sampled)
// against the default peak fit, at eight fractional disparities. Measured: peak fit rms
// 0.035 px, direct 0.028 px (0.025 px unsmoothed).
struct PerFeatureErrors {
  double rms = 0.0;
  double mean = 0.0;
};

PerFeatureErrors NoiselessErrors(const StereoMatchOptions& options) {
  const StereoRig rig;
  testing::TexturedPlaneWorld world(rig, 7);
  double sum = 0.0, sum_squares = 0.0;
  int count = 0;
  for (int phase = 0; phase < 8; ++phase) {
    const double disparity_px = 6.0 + phase / 8.0;
    const double altitude_m = rig.fx * rig.baseline_m / disparity_px;
    cv::Mat left_image, right_image;
    world.Render(testing::NadirCamFromScene(0.1, 0.2, altitude_m), &left_image, &right_image, 0.0);
    OrbExtractor extractor{FeatureOptions{}};
    FeatureSet left, right;
    extractor.Extract(left_image, &left);
    extractor.Extract(right_image, &right);
    std::vector<float> u_right;
    MatchStereo(left, right, cv::Mat(), rig, options, &u_right);
    for (int i = 0; i < left.size(); ++i) {
      if (u_right[i] < 0) continue;
      const double error = left.keypoints[i].pt.x - u_right[i] - disparity_px;
      if (std::fabs(error) > 0.5) continue;
      sum += error;
      sum_squares += error * error;
      ++count;
    }
  }
  EXPECT_GT(count, 2000);
  return {std::sqrt(sum_squares / std::max(count, 1)), sum / std::max(count, 1)};
}

TEST(StereoMatcherDirectTest, DirectAlignmentLowersThePerFeatureError) {
  const PerFeatureErrors peak_fit = NoiselessErrors(StereoMatchOptions{});
  StereoMatchOptions direct_options;
  direct_options.direct_subpixel_alignment = true;
  direct_options.direct_alignment_blur_px = 0.7;
  const PerFeatureErrors direct = NoiselessErrors(direct_options);
  std::printf(
      "noiseless per-feature disparity error: peak fit rms %.4f mean %+.4f, direct rms "
      "%.4f mean %+.4f px\n",
      peak_fit.rms, peak_fit.mean, direct.rms, direct.mean);
  EXPECT_LT(direct.rms, 0.85 * peak_fit.rms);
  EXPECT_LT(std::fabs(direct.mean), 0.003);
}

TEST(StereoMatcherDirectTest, OptionsRoundTripAndCheck) {
  StereoMatchOptions options;
  options.direct_subpixel_alignment = true;
  options.direct_alignment_blur_px = 1.3;
  StereoMatchOptions read;
  StereoMatchOptionsFromJson(StereoMatchOptionsToJson(options), "test", &read);
  EXPECT_TRUE(read.direct_subpixel_alignment);
  EXPECT_DOUBLE_EQ(read.direct_alignment_blur_px, 1.3);
  options.direct_alignment_blur_px = -1.0;
  EXPECT_THROW(options.Check(), std::invalid_argument);
}

TEST(StereoMatcherEmptyTest, BlackImagesGiveNoMatches) {
  StereoRig rig;
  cv::Mat black(rig.height, rig.width, CV_8UC1, cv::Scalar(0));
  OrbExtractor extractor{FeatureOptions{}};
  FeatureSet left;
  FeatureSet right;
  extractor.Extract(black, &left);
  extractor.Extract(black, &right);
  std::vector<float> u_right;
  const StereoMatchStats stats = MatchStereo(left, right, cv::Mat(), rig, StereoMatchOptions{},
                                             &u_right);
  EXPECT_EQ(left.size(), 0);
  EXPECT_EQ(stats.accepted, 0);
}

}  // namespace
}  // namespace pavemap
