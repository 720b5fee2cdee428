#include "stereo/spline_rows.h"

#include <cmath>
#include <vector>

namespace pavemap {
namespace {

// The two poles of the quintic B-spline's inverse filter (Unser, Aldroubi & Eden 1991).
constexpr double kPoles[2] = {-0.43057534709997379, -0.043096288203264653};
constexpr int kTaps = 6;      // support of the quintic B-spline
constexpr int kSteps = 1024;  // tabulated fractional offsets per pixel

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

// Weights of taps x0 - 2 .. x0 + 3 for x = x0 + step / kSteps, value and derivative.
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

// In place: samples -> B-spline coefficients of one row, mirror-symmetric boundaries
// (the recursive causal / anti-causal filter pair of each pole).
void PrefilterRow(float* row, int n) {
  if (n < 2) return;
  std::vector<double> c(row, row + n);
  double gain = 1.0;
  for (const double z : kPoles) gain *= (1.0 - z) * (1.0 - 1.0 / z);
  for (double& value : c) value *= gain;
  for (const double z : kPoles) {
    // Causal initial value: the mirrored signal's sum, truncated where z^k is negligible.
    const int horizon = std::min(n, static_cast<int>(std::ceil(std::log(1e-9) / std::log(std::abs(z)))));
    double sum = 0.0, power = 1.0;
    for (int k = 0; k < horizon; ++k) {
      sum += power * c[k];
      power *= z;
    }
    c[0] = sum;
    for (int k = 1; k < n; ++k) c[k] += z * c[k - 1];
    c[n - 1] = z / (z * z - 1.0) * (z * c[n - 2] + c[n - 1]);
    for (int k = n - 2; k >= 0; --k) c[k] = z * (c[k + 1] - c[k]);
  }
  for (int k = 0; k < n; ++k) row[k] = static_cast<float>(c[k]);
}

}  // namespace

QuinticSplineRows::QuinticSplineRows(const cv::Mat& image, int first_row, int row_step)
    : first_row_(first_row), row_step_(row_step) {
  CV_Assert(image.type() == CV_32FC1 && first_row >= 0 && row_step >= 1);
  coefficients_ = image.clone();
  for (int v = first_row; v < coefficients_.rows; v += row_step) {
    PrefilterRow(coefficients_.ptr<float>(v), coefficients_.cols);
  }
}

void QuinticSplineRows::Sample(int row, double x, float* value, float* derivative) const {
  CV_DbgAssert(row >= first_row_ && (row - first_row_) % row_step_ == 0 && Inside(x));
  const int x0 = static_cast<int>(x);
  const int step = static_cast<int>(std::lround((x - x0) * kSteps));
  const WeightTable& table = Weights();
  const float* w = &table.value[static_cast<size_t>(step) * kTaps];
  const float* dw = &table.derivative[static_cast<size_t>(step) * kTaps];
  const float* c = coefficients_.ptr<float>(row) + x0 - 2;
  float sum = 0.0f, slope = 0.0f;
  for (int t = 0; t < kTaps; ++t) {
    sum += w[t] * c[t];
    slope += dw[t] * c[t];
  }
  *value = sum;
  *derivative = slope;
}

}  // namespace pavemap
