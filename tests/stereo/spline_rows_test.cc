#include "stereo/spline_rows.h"

#include <gtest/gtest.h>

#include <cmath>
#include <functional>

namespace pavemap {
namespace {

// One row image of `cols` samples of f at the whole pixels.
cv::Mat SampledRow(int cols, const std::function<double(double)>& f) {
  cv::Mat row(1, cols, CV_32F);
  for (int x = 0; x < cols; ++x) row.at<float>(0, x) = static_cast<float>(f(x));
  return row;
}

// The cardinal quintic spline reproduces polynomials up to degree 5 away from the mirrored
// ends; at offsets on its 1/1024 px weight table the value and derivative are exact up to float
// rounding.
TEST(QuinticSplineRowsTest, ReproducesACubicAndItsDerivative) {
  const auto cubic = [](double x) { return 40.0 + 0.8 * x - 0.02 * x * x + 2e-4 * x * x * x; };
  const auto slope = [](double x) { return 0.8 - 0.04 * x + 6e-4 * x * x; };
  const QuinticSplineRows spline(SampledRow(120, cubic));
  for (double x = 30.0; x < 90.0; x += 1.0 + 37.0 / 1024.0) {
    ASSERT_TRUE(spline.Inside(x));
    float value = 0.0f, derivative = 0.0f;
    spline.Sample(0, x, &value, &derivative);
    EXPECT_NEAR(value, cubic(x), 2e-4) << "x " << x;
    EXPECT_NEAR(derivative, slope(x), 2e-4) << "x " << x;
  }
}

// Shifting a texture component by a fraction of a pixel: the interpolated sinusoid matches the
// shifted one. Bilinear interpolation misses by up to 0.29 (of a unit amplitude) at a 4 px
// wavelength and 0.13 at 6 px (half-pixel shift), and its phase error is what biased the ground
// plane (docs/stereo.md, "Sub-pixel sampling").
TEST(QuinticSplineRowsTest, ShiftsSinusoidsByFractionsOfAPixel) {
  for (const double wavelength : {4.0, 6.0, 10.0}) {
    const double k = 2.0 * M_PI / wavelength;
    const QuinticSplineRows spline(SampledRow(400, [&](double x) { return std::sin(k * x + 0.3); }));
    double worst_value = 0.0, worst_slope = 0.0;
    for (int x0 = 40; x0 < 360; ++x0) {
      for (int sixteenth = 1; sixteenth < 16; ++sixteenth) {
        const double x = x0 + sixteenth / 16.0;
        float value = 0.0f, derivative = 0.0f;
        spline.Sample(0, x, &value, &derivative);
        worst_value = std::max(worst_value, std::abs(value - std::sin(k * x + 0.3)));
        worst_slope = std::max(worst_slope, std::abs(derivative - k * std::cos(k * x + 0.3)) / k);
      }
    }
    EXPECT_LT(worst_value, wavelength < 5.0 ? 6e-3 : 1e-3) << "wavelength " << wavelength;
    EXPECT_LT(worst_slope, wavelength < 5.0 ? 2e-2 : 3e-3) << "wavelength " << wavelength;
  }
}

TEST(QuinticSplineRowsTest, InsideKeepsTheKernelOnTheRow) {
  const QuinticSplineRows spline(cv::Mat::zeros(3, 50, CV_32F));
  EXPECT_EQ(spline.cols(), 50);
  EXPECT_FALSE(spline.Inside(1.99));
  EXPECT_TRUE(spline.Inside(2.0));
  EXPECT_TRUE(spline.Inside(45.99));
  EXPECT_FALSE(spline.Inside(46.0));
}

// Only the rows first_row, first_row + row_step, ... are prefiltered, and each is read back as
// itself: row r of this image is the ramp 10 r + x.
TEST(QuinticSplineRowsTest, SampledRowsMapToTheirImageRows) {
  cv::Mat image(11, 40, CV_32F);
  for (int r = 0; r < image.rows; ++r) {
    for (int x = 0; x < image.cols; ++x) image.at<float>(r, x) = static_cast<float>(10 * r + x);
  }
  const QuinticSplineRows spline(image, 2, 4);  // rows 2, 6, 10
  for (const int row : {2, 6, 10}) {
    float value = 0.0f, derivative = 0.0f;
    spline.Sample(row, 17.25, &value, &derivative);
    EXPECT_NEAR(value, 10 * row + 17.25, 1e-3) << "row " << row;
    EXPECT_NEAR(derivative, 1.0, 1e-4) << "row " << row;
  }
}

// A run of samples at x, x + 1, ... gives what Sample gives at each (the same weights, the
// same taps), on a row that is not a polynomial.
TEST(QuinticSplineRowsTest, SampleRunMatchesSampleAtEveryPixelOfTheRun) {
  const QuinticSplineRows spline(SampledRow(
      64, [](double x) { return 100.0 + 40.0 * std::sin(0.9 * x) * std::cos(0.23 * x); }));
  constexpr int kCount = 11;
  for (const double x : {2.0, 7.3, 20.5, 48.999}) {
    float values[kCount], derivatives[kCount];
    spline.SampleRun(0, x, kCount, values, derivatives);
    for (int i = 0; i < kCount; ++i) {
      float value = 0.0f, derivative = 0.0f;
      spline.Sample(0, x + i, &value, &derivative);
      EXPECT_NEAR(values[i], value, 1e-4) << "x " << x << " + " << i;
      EXPECT_NEAR(derivatives[i], derivative, 1e-4) << "x " << x << " + " << i;
    }
  }
}

}  // namespace
}  // namespace pavemap
