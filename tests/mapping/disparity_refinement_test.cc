#include "mapping/disparity_refinement.h"

#include <gtest/gtest.h>

#include <opencv2/imgproc.hpp>
#include <random>

namespace pavemap {
namespace {

// A smooth random texture and its right view for a disparity field d(u) = a + b u.
void MakePair(double a, double b, cv::Mat* left, cv::Mat* right, cv::Mat* truth) {
  const cv::Size size(240, 120);
  cv::Mat noise(size.height * 2, size.width * 2, CV_32F);
  cv::RNG rng(5);
  rng.fill(noise, cv::RNG::UNIFORM, 0.0, 255.0);
  cv::GaussianBlur(noise, noise, cv::Size(0, 0), 1.5);
  cv::normalize(noise, noise, 20, 235, cv::NORM_MINMAX);
  cv::Mat texture = noise(cv::Rect(0, 0, size.width + 40, size.height)).clone();
  // left(u) = T(u + 20), right(u) = T(u + 20 + d(u_left)) approximately: build right by
  // sampling T at x_left = u + d, i.e. x_right = x_left - d.
  cv::Mat map_x(size, CV_32F), map_y(size, CV_32F), map_lx(size, CV_32F);
  *truth = cv::Mat(size, CV_32F);
  for (int v = 0; v < size.height; ++v) {
    for (int u = 0; u < size.width; ++u) {
      map_lx.at<float>(v, u) = static_cast<float>(u + 20);
      map_y.at<float>(v, u) = static_cast<float>(v);
      // Right pixel u sees the texture point whose left position uL satisfies uL - d(uL) = u.
      const double ul = (u + a) / (1.0 - b);
      map_x.at<float>(v, u) = static_cast<float>(ul + 20);
      truth->at<float>(v, u) = static_cast<float>(a + b * u);
    }
  }
  cv::Mat left_f, right_f;
  cv::remap(texture, left_f, map_lx, map_y, cv::INTER_CUBIC);
  cv::remap(texture, right_f, map_x, map_y, cv::INTER_CUBIC);
  left_f.convertTo(*left, CV_8U);
  right_f.convertTo(*right, CV_8U);
}

TEST(DisparityRefinementTest, RemovesPixelLockingOfARoundedStart) {
  cv::Mat left, right, truth;
  MakePair(7.0, 0.004, &left, &right, &truth);  // 7.0 .. 7.96 px across the image
  // An integer-locked start, as a biased sub-pixel step would give.
  cv::Mat start(truth.size(), CV_32F);
  for (int v = 0; v < truth.rows; ++v) {
    for (int u = 0; u < truth.cols; ++u) start.at<float>(v, u) = std::round(truth.at<float>(v, u));
  }
  DisparityRefinementOptions options;
  options.radius = 3;
  const cv::Mat refined = RefineDisparity(left, right, start, options);
  double sum_sq_start = 0.0, sum_sq_refined = 0.0;
  int n = 0;
  for (int v = 10; v < truth.rows - 10; ++v) {
    for (int u = 20; u < truth.cols - 10; ++u) {
      const double e0 = start.at<float>(v, u) - truth.at<float>(v, u);
      const double e1 = refined.at<float>(v, u) - truth.at<float>(v, u);
      sum_sq_start += e0 * e0;
      sum_sq_refined += e1 * e1;
      ++n;
    }
  }
  const double rms_start = std::sqrt(sum_sq_start / n), rms_refined = std::sqrt(sum_sq_refined / n);
  EXPECT_GT(rms_start, 0.25);
  // 0.31 px -> ~0.05 px (the rest: interpolation of the 8-bit pair).
  EXPECT_LT(rms_refined, 0.06) << "start " << rms_start;
}

TEST(DisparityRefinementTest, InvalidPixelsStayInvalidAndOffMeansUnchanged) {
  cv::Mat left, right, truth;
  MakePair(5.0, 0.0, &left, &right, &truth);
  cv::Mat start = truth.clone();
  start(cv::Rect(50, 50, 10, 10)).setTo(0.f);
  DisparityRefinementOptions on;
  on.radius = 3;
  const cv::Mat refined = RefineDisparity(left, right, start, on);
  EXPECT_EQ(cv::countNonZero(refined(cv::Rect(50, 50, 10, 10))), 0);
  DisparityRefinementOptions off;
  off.radius = 0;
  const cv::Mat same = RefineDisparity(left, right, start, off);
  EXPECT_EQ(cv::norm(same, start, cv::NORM_INF), 0.0);
  EXPECT_THROW(RefineDisparity(left, right, cv::Mat(3, 3, CV_32F), off), std::invalid_argument);
}

}  // namespace
}  // namespace pavemap
