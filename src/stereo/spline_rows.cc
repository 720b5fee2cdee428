#include "stereo/spline_rows.h"

#include <algorithm>
#include <cmath>
#include <vector>

namespace pavemap {
namespace {

// The two poles of the quintic B-spline's inverse filter (Unser, Aldroubi & Eden 1991).
constexpr double kPoles[2] = {-0.43057534709997379, -0.043096288203264653};
constexpr int kTaps = QuinticSplineRows::kTaps;
constexpr int kSteps = QuinticSplineRows::kSteps;

// (3 - |x|)^5_+ - 6 (2 - |x|)^5_+ + 15 (1 - |x|)^5_+, over 120, and its derivative.
double QuinticBSpline(double x) {
  const double a = std::abs(x);
  const auto p5 = [](double t) { return t > 0.0 ? t * t * t * t * t : 0.0; };
  return (p5(3.0 - a) - 6.0 * p5(2.0 - a) + 15.0 * p5(1.0 - a)) / 120.0;
}
double QuinticBSplineDerivative(double x) {
  const double a = std::abs(x);
  const auto p4 = [](double t) { return t > 0.0 ? t * t * t * t : 0.0; };
  const double magnitude = (-5.0 * p4(3.0 - a) + 30.0 * p4(2.0 - a) - 75.0 * p4(1.0 - a)) / 120.0;
  return x < 0.0 ? -magnitude : magnitude;
}

struct WeightTable {
  WeightTable() : value(static_cast<size_t>(kSteps + 1) * kTaps),
                  derivative(static_cast<size_t>(kSteps + 1) * kTaps) {
    for (int step = 0; step <= kSteps; ++step) {
      const double fraction = static_cast<double>(step) / kSteps;
      for (int t = 0; t < kTaps; ++t) {
        const double offset = fraction - (t - 2);
        value[step * kTaps + t] = static_cast<float>(QuinticBSpline(offset));
        derivative[step * kTaps + t] = static_cast<float>(QuinticBSplineDerivative(offset));
      }
    }
  }
  std::vector<float> value, derivative;
};

const WeightTable& Weights() {
  static const WeightTable table;
  return table;
}

// Samples -> B-spline coefficients of `lanes` rows of n >= 2 samples at once, interleaved:
// c[k * lanes + r] is sample k of row r, in and out. Mirror-symmetric boundaries: the recursive
// causal / anti-causal filter pair of each pole. The recursion along a row is a chain of
// dependent multiply-adds, so rows are filtered side by side (the inner loops over r
// vectorise). Float throughout: both poles are inside the unit circle, so the recursions are
// stable and their rounding stays near 1e-7.
template <int lanes>
void PrefilterInterleavedRows(int n, float* c) {
  double gain = 1.0;
  for (const double z : kPoles) gain *= (1.0 - z) * (1.0 - 1.0 / z);
  for (int k = 0; k < n * lanes; ++k) c[k] *= static_cast<float>(gain);
  for (const double pole : kPoles) {
    const float z = static_cast<float>(pole);
    // Causal initial value: the mirrored signal's sum, truncated where z^k < 1e-9.
    const int horizon =
        std::min(n, static_cast<int>(std::ceil(std::log(1e-9) / std::log(std::abs(pole)))));
    float sum[lanes] = {};
    float power = 1.0f;
    for (int k = 0; k < horizon; ++k) {
      for (int r = 0; r < lanes; ++r) sum[r] += power * c[k * lanes + r];
      power *= z;
    }
    for (int r = 0; r < lanes; ++r) c[r] = sum[r];
    for (int k = 1; k < n; ++k) {
      for (int r = 0; r < lanes; ++r) c[k * lanes + r] += z * c[(k - 1) * lanes + r];
    }
    const float end_gain = static_cast<float>(pole / (pole * pole - 1.0));
    for (int r = 0; r < lanes; ++r) {
      c[(n - 1) * lanes + r] = end_gain * (z * c[(n - 2) * lanes + r] + c[(n - 1) * lanes + r]);
    }
    for (int k = n - 2; k >= 0; --k) {
      for (int r = 0; r < lanes; ++r) c[k * lanes + r] = z * (c[(k + 1) * lanes + r] - c[k * lanes + r]);
    }
  }
}

}  // namespace

QuinticSplineRows::QuinticSplineRows(const cv::Mat& image, int first_row, int row_step)
    : first_row_(first_row), row_step_(row_step) {
  CV_Assert(image.type() == CV_32FC1 && image.cols >= 2 && first_row >= 0 && row_step >= 1);
  const int rows = first_row < image.rows ? (image.rows - first_row + row_step - 1) / row_step : 0;
  coefficients_.create(rows, image.cols, CV_32F);
  // Blocks of kLanes rows, interleaved into a scratch buffer, filtered side by side; the rows
  // past the last are zero.
  constexpr int kLanes = 8;
  const int n = image.cols;
  std::vector<float> interleaved(static_cast<size_t>(n) * kLanes);
  for (int block = 0; block < rows; block += kLanes) {
    std::fill(interleaved.begin(), interleaved.end(), 0.0f);
    const int lanes = std::min(kLanes, rows - block);
    for (int r = 0; r < lanes; ++r) {
      const float* samples = image.ptr<float>(first_row + (block + r) * row_step);
      for (int k = 0; k < n; ++k) interleaved[k * kLanes + r] = samples[k];
    }
    PrefilterInterleavedRows<kLanes>(n, interleaved.data());
    for (int r = 0; r < lanes; ++r) {
      float* out = coefficients_.ptr<float>(block + r);
      for (int k = 0; k < n; ++k) out[k] = interleaved[k * kLanes + r];
    }
  }
  const WeightTable& table = Weights();
  value_weights_ = table.value.data();
  derivative_weights_ = table.derivative.data();
}

}  // namespace pavemap
