#include "stereo/stereo_matcher.h"

#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <utility>
#include <vector>
#include <opencv2/calib3d.hpp>
#include <opencv2/core/utility.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/ximgproc/disparity_filter.hpp>

namespace pavemap {
namespace {

int ToOpenCvMode(SgbmMode mode) {
  switch (mode) {
    case SgbmMode::kSgbm:
      return cv::StereoSGBM::MODE_SGBM;
    case SgbmMode::kHh:
      return cv::StereoSGBM::MODE_HH;
    case SgbmMode::kSgbm3Way:
      return cv::StereoSGBM::MODE_SGBM_3WAY;
    case SgbmMode::kHh4:
      return cv::StereoSGBM::MODE_HH4;
  }
  return cv::StereoSGBM::MODE_SGBM_3WAY;
}

// Unnormalised box sum over a (2r+1)^2 window; outside the image counts as zero.
cv::Mat BoxSum(const cv::Mat& image, int radius) {
  cv::Mat sum;
  cv::boxFilter(image, sum, CV_64F, cv::Size(2 * radius + 1, 2 * radius + 1), cv::Point(-1, -1),
                false, cv::BORDER_CONSTANT);
  return sum;
}

// The crop of `image` to a multiple of `factor` and its INTER_AREA reduction.
cv::Mat Downsample(const cv::Mat& image, int factor) {
  if (factor <= 1) return image;
  const cv::Mat cropped =
      image(cv::Rect(0, 0, image.cols / factor * factor, image.rows / factor * factor));
  cv::Mat small;
  cv::resize(cropped, small, cv::Size(cropped.cols / factor, cropped.rows / factor), 0, 0,
             cv::INTER_AREA);
  return small;
}

}  // namespace

StereoMatcher::StereoMatcher(const StereoRig& rig, const StereoOptions& options)
    : rig_(rig), options_(options) {
  rig_.Check();
  options_.Check();
  options_.DisparityRange(rig_, &min_disparity_, &num_disparities_);
}

std::string StereoMatcher::PreparePair(const cv::Mat& left, const cv::Mat& right,
                                       cv::Mat* left_gray, cv::Mat* right_gray) const {
  if (left.empty() || right.empty()) return "empty image";
  if (left.size() != right.size()) {
    return "left and right images differ in size (" + std::to_string(left.cols) + "x" +
           std::to_string(left.rows) + " vs " + std::to_string(right.cols) + "x" +
           std::to_string(right.rows) + ")";
  }
  if (left.cols != rig_.width || left.rows != rig_.height) {
    return "image size " + std::to_string(left.cols) + "x" + std::to_string(left.rows) +
           " does not match the calibration (" + std::to_string(rig_.width) + "x" +
           std::to_string(rig_.height) + ")";
  }
  if (left.depth() != CV_8U || right.depth() != CV_8U) return "expected 8-bit images";
  const auto to_gray = [](const cv::Mat& image, cv::Mat* gray) {
    if (image.channels() == 1) {
      *gray = image;
    } else if (image.channels() == 3) {
      cv::cvtColor(image, *gray, cv::COLOR_BGR2GRAY);
    } else if (image.channels() == 4) {
      cv::cvtColor(image, *gray, cv::COLOR_BGRA2GRAY);
    } else {
      return false;
    }
    return true;
  };
  if (!to_gray(left, left_gray) || !to_gray(right, right_gray)) {
    return "expected gray, BGR or BGRA images";
  }
  return "";
}

std::string StereoMatcher::CheckPair(const cv::Mat& left, const cv::Mat& right) const {
  cv::Mat left_gray, right_gray;
  return PreparePair(left, right, &left_gray, &right_gray);
}

cv::Mat StereoMatcher::ComputeDisparity(const cv::Mat& left_gray, const cv::Mat& right_gray,
                                        int downsample) const {
  return ComputeDisparityRefined(left_gray, right_gray, downsample, options_.subpixel_iterations);
}

cv::Mat StereoMatcher::ComputeDisparityRefined(const cv::Mat& left_gray, const cv::Mat& right_gray,
                                               int downsample, int subpixel_iterations) const {
  CV_Assert(left_gray.type() == CV_8UC1 && right_gray.type() == CV_8UC1);
  int min_disparity = min_disparity_;
  int num_disparities = num_disparities_;
  if (downsample > 1) {
    if (options_.num_disparities > 0) {
      min_disparity = options_.min_disparity / downsample;
      num_disparities = std::max(16, (options_.num_disparities / downsample + 15) / 16 * 16);
    } else {
      options_.DisparityRange(DownsampleRig(rig_, downsample), &min_disparity, &num_disparities);
    }
  }
  const int block = options_.block_size;
  // Speckles are filtered below with sub-pixel range resolution, so SGBM's own filter is off.
  cv::Ptr<cv::StereoSGBM> sgbm = cv::StereoSGBM::create(
      min_disparity, num_disparities, block, options_.p1_factor * block * block,
      options_.p2_factor * block * block, options_.disp12_max_diff, options_.pre_filter_cap,
      options_.uniqueness_ratio, 0, 0, ToOpenCvMode(options_.mode));
  cv::Mat raw;  // CV_16S, disparity * 16, (min_disparity - 1) * 16 where invalid
  sgbm->compute(left_gray, right_gray, raw);
  const int invalid_raw = (min_disparity - 1) * 16;
  if (options_.wls_filter) {
    cv::Ptr<cv::StereoMatcher> right_matcher = cv::ximgproc::createRightMatcher(sgbm);
    cv::Mat right_raw;
    right_matcher->compute(right_gray, left_gray, right_raw);
    cv::Ptr<cv::ximgproc::DisparityWLSFilter> wls =
        cv::ximgproc::createDisparityWLSFilter(sgbm);
    wls->setLambda(options_.wls_lambda);
    wls->setSigmaColor(options_.wls_sigma_color);
    cv::Mat filtered;
    wls->filter(raw, left_gray, filtered, right_raw);
    raw = filtered;
  }
  if (options_.speckle_window_size > 0) {
    cv::filterSpeckles(raw, invalid_raw, options_.speckle_window_size,
                       std::max(1, static_cast<int>(std::lround(16.0 * options_.speckle_range_px))));
  }
  cv::Mat disparity(raw.size(), CV_32F);
  const int first_valid = std::max(1, min_disparity * 16);
  for (int v = 0; v < raw.rows; ++v) {
    const int16_t* in = raw.ptr<int16_t>(v);
    float* out = disparity.ptr<float>(v);
    for (int u = 0; u < raw.cols; ++u) {
      out[u] = in[u] >= first_valid ? in[u] * (1.0f / 16.0f) : 0.0f;
    }
  }
  if (subpixel_iterations > 0) {
    RefineDisparitySubpixel(left_gray, right_gray, options_.subpixel_radius, subpixel_iterations,
                            &disparity);
  }
  return disparity;
}

FrameStereo StereoMatcher::Compute(const cv::Mat& left, const cv::Mat& right,
                                   const StereoOutputs& outputs) const {
  FrameStereo result;
  cv::Mat left_gray, right_gray;
  result.failure = PreparePair(left, right, &left_gray, &right_gray);
  if (result.failure.empty()) {
    try {
      result.disparity = ComputeDisparity(left_gray, right_gray, 1);
    } catch (const cv::Exception& error) {
      result.failure = std::string("matching failed: ") + error.what();
    }
  }
  if (!result.failure.empty()) {
    result.plane.invalid_reason = result.failure;
    return result;
  }
  result.ok = true;
  result.valid_ratio = ValidRatio(result.disparity);
  result.confidence =
      DisparityConfidence(result.disparity, options_.confidence_radius, options_.confidence_sigma_px);
  if (outputs.depth) result.depth = DepthFromDisparity(result.disparity, rig_);
  if (outputs.points) result.points = PointsFromDisparity(result.disparity, rig_);
  if (outputs.normals) {
    result.normals = NormalMapFromDisparity(result.disparity, rig_, options_.normal_radius,
                                            options_.normal_min_valid_fraction,
                                            outputs.normals_downsample);
  }
  if (outputs.plane) {
    const int stride = options_.plane_sample_stride * options_.plane_downsample;
    result.plane = FitGroundPlane(SampleDisparity(result.disparity, stride), rig_, options_,
                                  result.valid_ratio);
    if (result.plane.valid && options_.plane_photometric_refinement) {
      RefinePlanePhotometric(left_gray, right_gray, result.disparity, 1, rig_, options_,
                             &result.plane);
    }
  }
  return result;
}

GroundPlane StereoMatcher::ComputeGroundPlane(const cv::Mat& left, const cv::Mat& right) const {
  GroundPlane plane;
  cv::Mat left_gray, right_gray;
  plane.invalid_reason = PreparePair(left, right, &left_gray, &right_gray);
  if (!plane.invalid_reason.empty()) return plane;
  const int factor = options_.plane_downsample;
  // The per-frame plane from sparse stereo, refined photometrically: no dense matching. The
  // thresholds of the SGBM path are in pixels of the downsampled pair; the same disparity
  // error is `factor` full-resolution pixels.
  StereoOptions full_options = options_;
  if (options_.plane_space == PlaneFitSpace::kDisparity) {
    full_options.ransac_threshold *= factor;
    full_options.max_rms_px *= factor;
  }
  if (options_.plane_seed == PlaneSeed::kSparse && options_.plane_photometric_refinement &&
      options_.plane_space == PlaneFitSpace::kDisparity) {
    int grid_points = 0;
    const std::vector<DisparitySample> samples = SparseRowMatches(
        left_gray, right_gray, min_disparity_, num_disparities_, options_.plane_seed_stride,
        options_.plane_seed_radius, options_.plane_seed_min_score, &grid_points);
    GroundPlane seeded = FitGroundPlane(
        samples, rig_, full_options,
        grid_points > 0 ? static_cast<double>(samples.size()) / grid_points : 0.0);
    if (seeded.valid && RefinePlanePhotometricSparse(left_gray, right_gray, samples,
                                                     options_.plane_seed_stride, rig_,
                                                     full_options, &seeded)) {
      seeded.seed = PlaneSeed::kSparse;
      return seeded;
    }
    // Too few matches, not planar enough, or the photometric step was rejected: the dense
    // seed below decides this frame.
  }
  const StereoRig small_rig = DownsampleRig(rig_, factor);
  const cv::Mat left_small = Downsample(left_gray, factor);
  const cv::Mat right_small = Downsample(right_gray, factor);
  const int subpixel_iterations = options_.plane_subpixel_iterations < 0
                                      ? options_.subpixel_iterations
                                      : options_.plane_subpixel_iterations;
  cv::Mat disparity;
  try {
    disparity =
        ComputeDisparityRefined(left_small, right_small, factor, subpixel_iterations);
  } catch (const cv::Exception& error) {
    plane.invalid_reason = std::string("matching failed: ") + error.what();
    return plane;
  }
  // The agreement threshold of the photometric refinement is in full-resolution pixels
  // (full_options; its max_rms_px is not used on this path: the fit below takes options_).
  const auto fit = [&] {
    GroundPlane fitted = FitGroundPlane(SampleDisparity(disparity, options_.plane_sample_stride),
                                        small_rig, options_, ValidRatio(disparity));
    const bool refined = fitted.valid && options_.plane_photometric_refinement &&
                         RefinePlanePhotometric(left_gray, right_gray, disparity, factor, rig_,
                                                full_options, &fitted);
    return std::make_pair(fitted, refined);
  };
  std::pair<GroundPlane, bool> result = fit();
  // The photometric step aligns the full-resolution pair, so the plane does not need a
  // sub-pixel disparity first (plane_subpixel_iterations = 0, the cheap path). Where it
  // cannot run or is rejected, the plane of the raw SGBM disparity would keep SGBM's pixel
  // locking (degrees at 3-7 px disparity): refine the disparity as the full path does and
  // fit again.
  if (!result.second && subpixel_iterations < options_.subpixel_iterations) {
    RefineDisparitySubpixel(left_small, right_small, options_.subpixel_radius,
                            options_.subpixel_iterations - subpixel_iterations, &disparity);
    result = fit();
  }
  plane = result.first;
  plane.disparity_coefficients =
      DisparityCoefficientsFromPlane(plane.normal_in_cam, plane.distance_m, rig_);
  return plane;
}

void RefineDisparitySubpixel(const cv::Mat& left_gray, const cv::Mat& right_gray, int radius,
                             int iterations, cv::Mat* disparity) {
  CV_Assert(left_gray.type() == CV_8UC1 && right_gray.type() == CV_8UC1);
  CV_Assert(disparity->type() == CV_32FC1 && disparity->size() == left_gray.size());
  const int rows = disparity->rows, cols = disparity->cols;
  cv::Mat left, right, gradient;
  left_gray.convertTo(left, CV_32F);
  right_gray.convertTo(right, CV_32F);
  // Bilinear interpolation of texture near the Nyquist limit is biased toward the samples;
  // a light blur of both images removes that content before the warp.
  cv::GaussianBlur(left, left, cv::Size(5, 5), 1.0);
  cv::GaussianBlur(right, right, cv::Size(5, 5), 1.0);
  cv::Scharr(right, gradient, CV_32F, 1, 0, 1.0 / 32.0);
  // The right image and its gradient as one 2-channel image: one remap per iteration warps
  // both with the same interpolation weights (per channel the same arithmetic as two remaps).
  cv::Mat right_and_gradient;
  cv::merge(std::vector<cv::Mat>{right, gradient}, right_and_gradient);
  const cv::Mat start = disparity->clone();
  const cv::Size window(2 * radius + 1, 2 * radius + 1);
  const auto box = [&](const cv::Mat& image) {
    cv::Mat sum;
    cv::boxFilter(image, sum, CV_32F, window, cv::Point(-1, -1), false, cv::BORDER_CONSTANT);
    return sum;
  };
  // Texture below this (sum of squared gradients per window pixel) keeps the SGBM value.
  const float min_texture = 1.0f * window.area();
  cv::Mat map_x(rows, cols, CV_32F), map_y(rows, cols, CV_32F), mask(rows, cols, CV_32F);
  for (int v = 0; v < rows; ++v) map_y.row(v).setTo(static_cast<float>(v));
  // Per pixel: masked gradient g, masked residual r, g^2 and g r; their window sums come from
  // one 4-channel box filter (each channel summed exactly as a 1-channel one).
  cv::Mat terms(rows, cols, CV_32FC4);
  for (int iteration = 0; iteration < iterations; ++iteration) {
    for (int v = 0; v < rows; ++v) {
      const float* d = disparity->ptr<float>(v);
      float* mx = map_x.ptr<float>(v);
      float* m = mask.ptr<float>(v);
      for (int u = 0; u < cols; ++u) {
        const bool valid = d[u] > 0.0f && u - d[u] >= 0.0f && u - d[u] <= cols - 1;
        mx[u] = valid ? u - d[u] : -10.0f;
        m[u] = valid ? 1.0f : 0.0f;
      }
    }
    cv::Mat warped;
    cv::remap(right_and_gradient, warped, map_x, map_y, cv::INTER_LINEAR, cv::BORDER_CONSTANT);
    for (int v = 0; v < rows; ++v) {
      const cv::Vec2f* w = warped.ptr<cv::Vec2f>(v);
      const float* l = left.ptr<float>(v);
      const float* m = mask.ptr<float>(v);
      cv::Vec4f* t = terms.ptr<cv::Vec4f>(v);
      for (int u = 0; u < cols; ++u) {
        const float residual = (w[u][0] - l[u]) * m[u];
        const float g = w[u][1] * m[u];
        t[u] = cv::Vec4f(g, residual, g * g, g * residual);
      }
    }
    const cv::Mat s1 = box(mask), sums = box(terms);
    cv::parallel_for_(cv::Range(0, rows), [&](const cv::Range& range) {
      for (int v = range.start; v < range.end; ++v) {
        float* d = disparity->ptr<float>(v);
        const float* d0 = start.ptr<float>(v);
        const float* count = s1.ptr<float>(v);
        const cv::Vec4f* sum = sums.ptr<cv::Vec4f>(v);
        for (int u = 0; u < cols; ++u) {
          const float n = count[u];
          if (!(d[u] > 0.0f) || n < 0.5f * window.area()) continue;
          // Offset-compensated normal equation: r = I_r(u - d) - I_l, dr/dd = -g.
          const float sg = sum[u][0], sr = sum[u][1], sgg = sum[u][2], sgr = sum[u][3];
          const float mean_g = sg / n;
          const float hessian = sgg - mean_g * sg;
          if (hessian < min_texture) continue;
          const float rhs = sgr - mean_g * sr;
          const float step = std::max(-0.5f, std::min(0.5f, rhs / hessian));
          const float refined = d[u] + step;
          if (std::abs(refined - d0[u]) <= 1.0f && refined > 0.0f) d[u] = refined;
        }
      }
    });
  }
}

double ValidRatio(const cv::Mat& disparity) {
  if (disparity.empty()) return 0.0;
  return static_cast<double>(cv::countNonZero(disparity > 0.0f)) / disparity.total();
}

cv::Mat DisparityConfidence(const cv::Mat& disparity, int radius, double sigma_px) {
  CV_Assert(disparity.type() == CV_32FC1);
  // Per pixel (valid, d, d^2) with d = 0 where invalid, summed by one 3-channel box filter
  // (each channel exactly as a 1-channel one).
  cv::Mat moments(disparity.size(), CV_64FC3);
  for (int v = 0; v < disparity.rows; ++v) {
    const float* d = disparity.ptr<float>(v);
    cv::Vec3d* out = moments.ptr<cv::Vec3d>(v);
    for (int u = 0; u < disparity.cols; ++u) {
      const double valid = d[u] > 0.0f ? 1.0 : 0.0;
      const double value = static_cast<double>(d[u]) * valid;
      out[u] = cv::Vec3d(valid, value, value * value);
    }
  }
  const cv::Mat sums = BoxSum(moments, radius);
  const double window = (2.0 * radius + 1) * (2.0 * radius + 1);
  const double inverse_two_sigma2 = 1.0 / (2.0 * sigma_px * sigma_px);
  cv::Mat confidence(disparity.size(), CV_32F, cv::Scalar(0));
  cv::parallel_for_(cv::Range(0, disparity.rows), [&](const cv::Range& rows) {
    for (int v = rows.start; v < rows.end; ++v) {
      const float* d = disparity.ptr<float>(v);
      const cv::Vec3d* sum = sums.ptr<cv::Vec3d>(v);
      float* out = confidence.ptr<float>(v);
      for (int u = 0; u < disparity.cols; ++u) {
        const double n = sum[u][0];
        if (!(d[u] > 0.0f) || n < 2.0) continue;
        const double mean = sum[u][1] / n;
        const double variance = std::max(0.0, sum[u][2] / n - mean * mean);
        out[u] = static_cast<float>(n / window * std::exp(-variance * inverse_two_sigma2));
      }
    }
  });
  return confidence;
}

cv::Mat DepthFromDisparity(const cv::Mat& disparity, const StereoRig& rig) {
  CV_Assert(disparity.type() == CV_32FC1);
  cv::Mat depth(disparity.size(), CV_32F, cv::Scalar(0));
  const float focal_baseline = static_cast<float>(rig.fx * rig.baseline_m);
  for (int v = 0; v < disparity.rows; ++v) {
    const float* d = disparity.ptr<float>(v);
    float* z = depth.ptr<float>(v);
    for (int u = 0; u < disparity.cols; ++u) {
      if (d[u] > 0.0f) z[u] = focal_baseline / d[u];
    }
  }
  return depth;
}

cv::Mat PointsFromDisparity(const cv::Mat& disparity, const StereoRig& rig) {
  CV_Assert(disparity.type() == CV_32FC1);
  cv::Mat points(disparity.size(), CV_32FC3, cv::Scalar::all(0));
  const double focal_baseline = rig.fx * rig.baseline_m;
  for (int v = 0; v < disparity.rows; ++v) {
    const float* d = disparity.ptr<float>(v);
    cv::Vec3f* out = points.ptr<cv::Vec3f>(v);
    for (int u = 0; u < disparity.cols; ++u) {
      if (!(d[u] > 0.0f)) continue;
      const double z = focal_baseline / d[u];
      out[u] = cv::Vec3f(static_cast<float>((u - rig.cx) * z / rig.fx),
                         static_cast<float>((v - rig.cy) * z / rig.fy), static_cast<float>(z));
    }
  }
  return points;
}

cv::Mat NormalMapFromDisparity(const cv::Mat& disparity, const StereoRig& rig, int radius,
                               double min_valid_fraction) {
  CV_Assert(disparity.type() == CV_32FC1 && radius >= 1);
  const int rows = disparity.rows, cols = disparity.cols;
  // Moments of the valid samples in three 3-channel images (three box filters instead of
  // nine). Coordinates are taken about the principal point so float sums keep ~1e-4 relative
  // precision after centring (boxFilter accumulates in double internally).
  cv::Mat m0(rows, cols, CV_32FC3), m1(rows, cols, CV_32FC3), m2(rows, cols, CV_32FC3);
  for (int v = 0; v < rows; ++v) {
    const float* d = disparity.ptr<float>(v);
    cv::Vec3f* a = m0.ptr<cv::Vec3f>(v);
    cv::Vec3f* b = m1.ptr<cv::Vec3f>(v);
    cv::Vec3f* c = m2.ptr<cv::Vec3f>(v);
    const float y = static_cast<float>(v - rig.cy);
    for (int u = 0; u < cols; ++u) {
      if (!(d[u] > 0.0f)) {
        a[u] = b[u] = c[u] = cv::Vec3f(0, 0, 0);
        continue;
      }
      const float x = static_cast<float>(u - rig.cx);
      a[u] = cv::Vec3f(1.0f, x, y);
      b[u] = cv::Vec3f(d[u], x * x, x * y);
      c[u] = cv::Vec3f(y * y, x * d[u], y * d[u]);
    }
  }
  const cv::Size window(2 * radius + 1, 2 * radius + 1);
  cv::Mat s0, s1, s2;
  cv::boxFilter(m0, s0, CV_32F, window, cv::Point(-1, -1), false, cv::BORDER_CONSTANT);
  cv::boxFilter(m1, s1, CV_32F, window, cv::Point(-1, -1), false, cv::BORDER_CONSTANT);
  cv::boxFilter(m2, s2, CV_32F, window, cv::Point(-1, -1), false, cv::BORDER_CONSTANT);
  const double min_count = std::max(3.0, min_valid_fraction * window.area());
  cv::Mat normals(rows, cols, CV_32FC3, cv::Scalar::all(0));
  cv::parallel_for_(cv::Range(0, rows), [&](const cv::Range& range) {
    for (int v = range.start; v < range.end; ++v) {
      const float* d = disparity.ptr<float>(v);
      const cv::Vec3f* a = s0.ptr<cv::Vec3f>(v);
      const cv::Vec3f* b = s1.ptr<cv::Vec3f>(v);
      const cv::Vec3f* c = s2.ptr<cv::Vec3f>(v);
      cv::Vec3f* out = normals.ptr<cv::Vec3f>(v);
      const double y0 = v - rig.cy;
      for (int u = 0; u < cols; ++u) {
        const double n = a[u][0];
        if (!(d[u] > 0.0f) || n < min_count) continue;
        const double x0 = u - rig.cx;
        const double sx = a[u][1], sy = a[u][2], sd = b[u][0];
        // Moments about the window centre (x0, y0).
        const double cx = sx - x0 * n;
        const double cy = sy - y0 * n;
        const double cxx = b[u][1] - 2.0 * x0 * sx + x0 * x0 * n;
        const double cxy = b[u][2] - x0 * sy - y0 * sx + x0 * y0 * n;
        const double cyy = c[u][0] - 2.0 * y0 * sy + y0 * y0 * n;
        const double cxd = c[u][1] - x0 * sd;
        const double cyd = c[u][2] - y0 * sd;
        // Solve [cxx cxy cx; cxy cyy cy; cx cy n] [a b c0] = [cxd cyd sd] by Cramer's rule.
        const double det = cxx * (cyy * n - cy * cy) - cxy * (cxy * n - cy * cx) +
                           cx * (cxy * cy - cyy * cx);
        if (!(std::abs(det) > 1e-6 * n * n * n)) continue;
        const double slope_u = (cxd * (cyy * n - cy * cy) - cxy * (cyd * n - cy * sd) +
                                cx * (cyd * cy - cyy * sd)) / det;
        const double slope_v = (cxx * (cyd * n - sd * cy) - cxd * (cxy * n - cy * cx) +
                                cx * (cxy * sd - cyd * cx)) / det;
        const double centre = (cxx * (cyy * sd - cy * cyd) - cxy * (cxy * sd - cx * cyd) +
                               cxd * (cxy * cy - cyy * cx)) / det;
        if (!(centre > 0.0)) continue;
        // Disparity slope_u*dx + slope_v*dy + centre around the pixel; m ~ the plane normal
        // pointing away from the camera (see PlaneFromDisparityCoefficients).
        const double mx = slope_u * rig.fx, my = slope_v * rig.fy;
        const double mz = centre - slope_u * x0 - slope_v * y0;
        const double norm = std::sqrt(mx * mx + my * my + mz * mz);
        if (!(norm > 0.0)) continue;
        out[u] = cv::Vec3f(static_cast<float>(-mx / norm), static_cast<float>(-my / norm),
                           static_cast<float>(-mz / norm));
      }
    }
  });
  return normals;
}

cv::Mat NormalMapFromDisparity(const cv::Mat& disparity, const StereoRig& rig, int radius,
                               double min_valid_fraction, int downsample) {
  if (downsample <= 1) return NormalMapFromDisparity(disparity, rig, radius, min_valid_fraction);
  CV_Assert(disparity.type() == CV_32FC1 && radius >= 1);
  const int f = downsample;
  const int small_rows = disparity.rows / f, small_cols = disparity.cols / f;
  if (small_rows < 1 || small_cols < 1) {
    return NormalMapFromDisparity(disparity, rig, radius, min_valid_fraction);
  }
  // Block means of the valid disparities, in pixels of the small image (disparity / f); the
  // small rig puts each block at the centre of its full-resolution pixels.
  cv::Mat small(small_rows, small_cols, CV_32F, cv::Scalar(0));
  for (int i = 0; i < small_rows; ++i) {
    float* out = small.ptr<float>(i);
    for (int j = 0; j < small_cols; ++j) {
      double sum = 0.0;
      int count = 0;
      for (int dv = 0; dv < f; ++dv) {
        const float* d = disparity.ptr<float>(i * f + dv) + j * f;
        for (int du = 0; du < f; ++du) {
          if (d[du] > 0.0f) {
            sum += d[du];
            ++count;
          }
        }
      }
      if (2 * count >= f * f) out[j] = static_cast<float>(sum / count / f);
    }
  }
  // Same window width in full-resolution pixels: 2r+1 = f (2r'+1).
  const int small_radius =
      std::max(1, static_cast<int>(std::lround((static_cast<double>(2 * radius + 1) / f - 1.0) / 2.0)));
  const cv::Mat small_normals =
      NormalMapFromDisparity(small, DownsampleRig(rig, f), small_radius, min_valid_fraction);
  cv::Mat normals(disparity.size(), CV_32FC3, cv::Scalar::all(0));
  for (int v = 0; v < disparity.rows; ++v) {
    const float* d = disparity.ptr<float>(v);
    const cv::Vec3f* in = small_normals.ptr<cv::Vec3f>(std::min(v / f, small_rows - 1));
    cv::Vec3f* out = normals.ptr<cv::Vec3f>(v);
    for (int u = 0; u < disparity.cols; ++u) {
      if (d[u] > 0.0f) out[u] = in[std::min(u / f, small_cols - 1)];
    }
  }
  return normals;
}

}  // namespace pavemap
