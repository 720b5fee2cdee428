#include "mapping/disparity_refinement.h"

#include <opencv2/imgproc.hpp>
#include <stdexcept>

namespace pavemap {

cv::Mat RefineDisparity(const cv::Mat& left_gray, const cv::Mat& right_gray,
                        const cv::Mat& disparity, const DisparityRefinementOptions& options) {
  if (left_gray.type() != CV_8UC1 || right_gray.type() != CV_8UC1 ||
      disparity.type() != CV_32FC1 || left_gray.size() != disparity.size() ||
      right_gray.size() != disparity.size()) {
    throw std::invalid_argument(
        "RefineDisparity: expected CV_8UC1 images and a CV_32FC1 disparity of one size");
  }
  if (options.radius <= 0 || options.iterations <= 0) return disparity.clone();
  cv::Mat left, right;
  left_gray.convertTo(left, CV_32F);
  right_gray.convertTo(right, CV_32F);
  // x-gradient of the right image, sampled at the same warped positions as the image.
  cv::Mat right_dx;
  cv::Sobel(right, right_dx, CV_32F, 1, 0, 3, 1.0 / 8.0);

  const cv::Mat valid = disparity > 0.f;
  cv::Mat d = disparity.clone();
  d.setTo(0.f, ~valid);
  const cv::Size window(2 * options.radius + 1, 2 * options.radius + 1);
  const double sigma = 0.5 * options.radius + 0.5;

  cv::Mat map_x(d.size(), CV_32F), map_y(d.size(), CV_32F);
  for (int v = 0; v < d.rows; ++v) {
    float* my = map_y.ptr<float>(v);
    for (int u = 0; u < d.cols; ++u) my[u] = static_cast<float>(v);
  }
  cv::Mat warped, warped_dx, residual, g_r, g_g, sum_gr, sum_gg, in_image;
  cv::Mat ok_energy;
  for (int iteration = 0; iteration < options.iterations; ++iteration) {
    for (int v = 0; v < d.rows; ++v) {
      const float* dv = d.ptr<float>(v);
      float* mx = map_x.ptr<float>(v);
      for (int u = 0; u < d.cols; ++u) mx[u] = static_cast<float>(u) - dv[u];
    }
    // Cubic: bilinear interpolation is itself biased toward integer shifts.
    cv::remap(right, warped, map_x, map_y, cv::INTER_CUBIC, cv::BORDER_REPLICATE);
    cv::remap(right_dx, warped_dx, map_x, map_y, cv::INTER_LINEAR, cv::BORDER_REPLICATE);
    // r = I_L(u) - I_R(u - d); dr/dd = +I_R_x(u - d): Gauss-Newton step dd = -sum(g r)/sum(g^2).
    residual = left - warped;
    in_image = (map_x >= 0.f) & (map_x <= static_cast<float>(d.cols - 1)) & valid;
    cv::multiply(warped_dx, residual, g_r);
    cv::multiply(warped_dx, warped_dx, g_g);
    g_r.setTo(0.f, ~in_image);
    g_g.setTo(0.f, ~in_image);
    // A Gaussian window, not a box: each pixel's step mixes its neighbours' residuals (each
    // at its own disparity), and a box filter's negative side lobes would amplify some
    // spatial frequencies of the error from one iteration to the next. Sums normalised to
    // means, so the energy threshold is per pixel.
    cv::GaussianBlur(g_r, sum_gr, window, sigma);
    cv::GaussianBlur(g_g, sum_gg, window, sigma);
    ok_energy = sum_gg > options.min_gradient_energy;
    for (int v = 0; v < d.rows; ++v) {
      float* dv = d.ptr<float>(v);
      const float* gr = sum_gr.ptr<float>(v);
      const float* gg = sum_gg.ptr<float>(v);
      const std::uint8_t* ok = ok_energy.ptr<std::uint8_t>(v);
      const std::uint8_t* in = in_image.ptr<std::uint8_t>(v);
      for (int u = 0; u < d.cols; ++u) {
        if (!ok[u] || !in[u]) continue;
        dv[u] += -gr[u] / gg[u];
      }
    }
  }
  // Keep SGBM where the refinement wandered off.
  cv::Mat refined = disparity.clone();
  for (int v = 0; v < d.rows; ++v) {
    const float* start = disparity.ptr<float>(v);
    const float* dv = d.ptr<float>(v);
    float* out = refined.ptr<float>(v);
    for (int u = 0; u < d.cols; ++u) {
      if (start[u] <= 0.f) continue;
      if (std::abs(dv[u] - start[u]) <= options.max_change_px && dv[u] > 0.f) out[u] = dv[u];
    }
  }
  return refined;
}

}  // namespace pavemap
