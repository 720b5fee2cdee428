#include "ba/normal_weight.h"

#include <algorithm>
#include <cmath>

#include "ba/cost_functions.h"
#include "core/error.h"
#include "core/median.h"

namespace pavemap {
namespace {

constexpr int kMinSamples = 8;
// Lags whose autocorrelation falls below this end the sum (noise would only add variance).
constexpr double kMinAutocorrelation = 0.05;

}  // namespace

const char* ToString(NormalWeightMode mode) {
  switch (mode) {
    case NormalWeightMode::kFixed:
      return "fixed";
    case NormalWeightMode::kAuto:
      return "auto";
  }
  return "?";
}

NormalWeightMode ParseNormalWeightMode(const std::string& name, const std::string& context) {
  if (name == "fixed") return NormalWeightMode::kFixed;
  if (name == "auto") return NormalWeightMode::kAuto;
  throw InputError(context + ": unknown normal weight mode '" + name + "' (expected fixed or auto)");
}

NormalWeightEstimate EstimateNormalWeight(const std::vector<Eigen::Vector2d>& residuals,
                                          double min_sigma_rad, double max_weight) {
  NormalWeightEstimate estimate;
  const int n = static_cast<int>(residuals.size());
  estimate.num_samples = n;
  if (n < kMinSamples) return estimate;
  // Robust mean square of one component about zero: a bias is part of the error.
  std::vector<double> magnitudes;
  magnitudes.reserve(2 * n);
  for (const Eigen::Vector2d& r : residuals) {
    magnitudes.push_back(std::abs(r.x()));
    magnitudes.push_back(std::abs(r.y()));
  }
  // Mean square of the components within 3 robust σ (1.4826 MAD about zero): exact for a
  // constant bias, ~3 % low for Gaussian noise, and blind to a few wild n_k.
  const double clip = 3.0 * std::max(1.4826 * Median(magnitudes), min_sigma_rad);
  double sum_squares = 0.0;
  int inliers = 0;
  for (double m : magnitudes) {
    if (m > clip) continue;
    sum_squares += m * m;
    ++inliers;
  }
  const double sigma = std::max(std::sqrt(sum_squares / std::max(inliers, 1)), min_sigma_rad);
  // Autocorrelation of the clipped series (outliers would dominate the products).
  std::vector<Eigen::Vector2d> clipped(residuals);
  for (Eigen::Vector2d& r : clipped) r = r.cwiseMax(-clip).cwiseMin(clip);
  double lag0 = 0.0;
  for (const Eigen::Vector2d& r : clipped) lag0 += r.squaredNorm();
  double tau = 1.0;
  if (lag0 > 0.0) {
    for (int lag = 1; lag <= n / 2; ++lag) {
      double sum = 0.0;
      for (int k = 0; k + lag < n; ++k) sum += clipped[k].dot(clipped[k + lag]);
      // Normalised by the pairs actually summed, so long lags are not biased towards 0.
      const double rho = (sum / (n - lag)) / (lag0 / n);
      if (rho < kMinAutocorrelation) break;
      tau += 2.0 * rho;
    }
  }
  tau = std::min(tau, static_cast<double>(n));
  estimate.valid = true;
  estimate.sigma_rad = sigma;
  estimate.tau = tau;
  estimate.weight = std::min(1.0 / (tau * sigma * sigma), max_weight);
  return estimate;
}

Eigen::Vector2d NormalResidual(const Eigen::Matrix3d& rotation_cam_from_world,
                               const Eigen::Vector3d& normal_in_world,
                               const Eigen::Vector3d& normal_in_cam) {
  const Eigen::Vector3d n_w = normal_in_world.normalized();
  const Eigen::Vector3d measured_in_world =
      rotation_cam_from_world.transpose() * normal_in_cam.normalized();
  return TangentBasis(n_w) * (n_w - measured_in_world);
}

}  // namespace pavemap
