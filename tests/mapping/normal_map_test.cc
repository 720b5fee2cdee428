// The map stage's keyframe normals come from the block-averaged disparity
// (mapping.fusion.normal_downsample): they must match the full-resolution normal map.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>
#include <vector>

#include <opencv2/core.hpp>

#include "core/stereo_rig.h"
#include "stereo/stereo_matcher.h"

namespace pavemap {
namespace {

StereoRig Rig() {
  StereoRig rig;
  rig.width = 320;
  rig.height = 240;
  rig.fx = rig.fy = 300.0;
  rig.cx = 159.5;
  rig.cy = 119.5;
  rig.baseline_m = 0.05;
  return rig;
}

// Disparity of the plane n . p = offset seen by the rig (d = fx b n.ray / offset), with
// Gaussian noise, a hole and a ragged invalid border.
cv::Mat PlaneDisparity(const StereoRig& rig, const cv::Vec3d& n, double offset, double noise_px) {
  std::mt19937 rng(3);
  std::normal_distribution<double> noise(0.0, noise_px);
  cv::Mat disparity(rig.height, rig.width, CV_32F, cv::Scalar(0));
  for (int v = 0; v < rig.height; ++v) {
    for (int u = 0; u < rig.width; ++u) {
      if (u < 10 + (v % 7) || (std::hypot(u - 200, v - 80) < 20)) continue;
      const cv::Vec3d ray((u - rig.cx) / rig.fx, (v - rig.cy) / rig.fy, 1.0);
      disparity.at<float>(v, u) = static_cast<float>(rig.fx * rig.baseline_m * n.dot(ray) / offset + noise(rng));
    }
  }
  return disparity;
}

double AngleDeg(const cv::Vec3f& a, const cv::Vec3f& b) {
  return std::acos(std::clamp(static_cast<double>(a.dot(b)) / (cv::norm(a) * cv::norm(b)), -1.0, 1.0)) * 180.0 / M_PI;
}

TEST(CoarseNormalMapTest, MatchesTheFullResolutionNormalsOnATiltedPlane) {
  const StereoRig rig = Rig();
  cv::Vec3d n(0.15, -0.25, 1.0);
  n /= cv::norm(n);
  const cv::Mat disparity = PlaneDisparity(rig, n, 2.5, 0.1);
  const cv::Mat full = NormalMapFromDisparity(disparity, rig, 15, 0.5);
  const cv::Mat coarse = NormalMapFromDisparity(disparity, rig, 15, 0.5, 2);
  ASSERT_EQ(coarse.type(), CV_32FC3);
  ASSERT_EQ(coarse.size(), disparity.size());
  // The normal points toward the camera: -n.
  const cv::Vec3f truth(static_cast<float>(-n[0]), static_cast<float>(-n[1]), static_cast<float>(-n[2]));
  int both = 0, coarse_only = 0, full_only = 0;
  std::vector<double> coarse_error, full_error, coarse_vs_full;
  for (int v = 0; v < rig.height; ++v) {
    for (int u = 0; u < rig.width; ++u) {
      const cv::Vec3f c = coarse.at<cv::Vec3f>(v, u), f = full.at<cv::Vec3f>(v, u);
      const bool has_c = cv::norm(c) > 0.5, has_f = cv::norm(f) > 0.5;
      if (has_c && disparity.at<float>(v, u) <= 0.f) ADD_FAILURE() << "normal on an invalid pixel";
      if (has_c && has_f) {
        ++both;
        coarse_error.push_back(AngleDeg(c, truth));
        full_error.push_back(AngleDeg(f, truth));
        coarse_vs_full.push_back(AngleDeg(c, f));
      }
      coarse_only += has_c && !has_f;
      full_only += has_f && !has_c;
    }
  }
  EXPECT_GT(both, 0.8 * rig.width * rig.height);
  EXPECT_LT(coarse_only + full_only, 0.03 * both);
  // As accurate as the full-resolution map (the window is as wide), edges included.
  const auto percentile = [](std::vector<double> values, double q) {
    std::sort(values.begin(), values.end());
    return values[static_cast<size_t>(q * (values.size() - 1))];
  };
  EXPECT_LT(percentile(coarse_error, 0.5), 2.0);
  EXPECT_LT(percentile(coarse_error, 0.5), 1.2 * percentile(full_error, 0.5) + 0.05);
  EXPECT_LT(percentile(coarse_error, 0.99), 1.2 * percentile(full_error, 0.99) + 0.2);
  EXPECT_LT(percentile(coarse_vs_full, 0.95), 2.0);
  std::printf("angle to the truth (deg): coarse median %.3f p99 %.3f, full median %.3f p99 %.3f; "
              "coarse vs full p95 %.3f\n", percentile(coarse_error, 0.5), percentile(coarse_error, 0.99),
              percentile(full_error, 0.5), percentile(full_error, 0.99), percentile(coarse_vs_full, 0.95));
}

TEST(CoarseNormalMapTest, DownsampleOneIsTheFullResolutionMap) {
  const StereoRig rig = Rig();
  const cv::Mat disparity = PlaneDisparity(rig, cv::Vec3d(0, 0, 1), 2.0, 0.05);
  const cv::Mat a = NormalMapFromDisparity(disparity, rig, 7, 0.5);
  const cv::Mat b = NormalMapFromDisparity(disparity, rig, 7, 0.5, 1);
  EXPECT_EQ(cv::norm(a, b, cv::NORM_INF), 0.0);
}

}  // namespace
}  // namespace pavemap
