#pragma once

// Sub-pixel sampling of an image along its rows by quintic B-spline interpolation. The
// photometric ground-plane fit shifts the right image along x (the pair is rectified) by
// fractions of a pixel that run through every value across the rows of a tilted road. Any
// interpolator shifts a texture component by slightly more or less than asked, by an amount
// that depends on the fractional part of the shift; bilinear interpolation does so by up to
// 0.05 px at a 4 px wavelength, and Lanczos-4 by 0.003-0.01 px at every wavelength. Summed over
// the image, that periodic bias tilts the fitted plane about the baseline by tenths (bilinear)
// or hundredths (Lanczos) of a degree at 5-7 m, where 0.01 px of disparity across the image is
// 0.15 degrees. The cardinal quintic spline reproduces polynomials up to degree 5; its error is
// below 0.001 px for wavelengths of 4 px and more (docs/stereo.md, "Sub-pixel sampling").

#include <opencv2/core.hpp>

namespace pavemap {

class QuinticSplineRows {
 public:
  static constexpr int kTaps = 6;      // support of the quintic B-spline
  static constexpr int kSteps = 1024;  // tabulated fractional offsets per pixel

  // `image` CV_32FC1. The spline coefficients of rows first_row, first_row + row_step, ... are
  // computed once (a recursive filter, mirror boundaries); only those rows can be sampled.
  explicit QuinticSplineRows(const cv::Mat& image, int first_row = 0, int row_step = 1);

  int cols() const { return coefficients_.cols; }

  // Whether x can be sampled without the kernel leaving the row.
  bool Inside(double x) const { return x >= 2.0 && x < cols() - 4; }

  // The interpolated value at (x, row) and its derivative along x. Requires Inside(x) and one
  // of the rows given to the constructor. Inline: the photometric fit calls it per pixel and
  // iteration.
  void Sample(int row, double x, float* value, float* derivative) const {
    CV_DbgAssert(row >= first_row_ && (row - first_row_) % row_step_ == 0 && Inside(x));
    const int x0 = static_cast<int>(x);
    const int step = static_cast<int>((x - x0) * kSteps + 0.5);
    const float* w = value_weights_ + step * kTaps;
    const float* dw = derivative_weights_ + step * kTaps;
    const float* c = coefficients_.ptr<float>((row - first_row_) / row_step_) + x0 - 2;
    float sum = 0.0f, slope = 0.0f;
    for (int t = 0; t < kTaps; ++t) {
      sum += w[t] * c[t];
      slope += dw[t] * c[t];
    }
    *value = sum;
    *derivative = slope;
  }

  // Values and derivatives at x, x + 1, ..., x + count - 1 of one row: the samples share their
  // fractional part, hence their weights, so this is one 6-tap filter run (it vectorises) rather
  // than `count` calls of Sample. Requires Inside(x) and Inside(x + count - 1).
  void SampleRun(int row, double x, int count, float* values, float* derivatives) const {
    CV_DbgAssert(row >= first_row_ && (row - first_row_) % row_step_ == 0 && Inside(x) &&
                 Inside(x + count - 1));
    const int x0 = static_cast<int>(x);
    const int step = static_cast<int>((x - x0) * kSteps + 0.5);
    const float* w = value_weights_ + step * kTaps;
    const float* dw = derivative_weights_ + step * kTaps;
    const float* c = coefficients_.ptr<float>((row - first_row_) / row_step_) + x0 - 2;
    for (int i = 0; i < count; ++i) {
      float sum = 0.0f, slope = 0.0f;
      for (int t = 0; t < kTaps; ++t) {
        sum += w[t] * c[i + t];
        slope += dw[t] * c[i + t];
      }
      values[i] = sum;
      derivatives[i] = slope;
    }
  }

 private:
  cv::Mat coefficients_;  // one row per sampled image row
  int first_row_, row_step_;
  // Weights of taps x0 - 2 .. x0 + 3 for x = x0 + step / kSteps, (kSteps + 1) x kTaps.
  const float* value_weights_;
  const float* derivative_weights_;
};

}  // namespace pavemap
