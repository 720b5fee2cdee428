#include "ba/normal_weight.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <random>
#include <vector>

#include "core/error.h"

namespace pavemap {
namespace {

std::vector<Eigen::Vector2d> WhiteNoise(int n, double sigma, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> noise(0.0, sigma);
  std::vector<Eigen::Vector2d> residuals(n);
  for (Eigen::Vector2d& r : residuals) r = Eigen::Vector2d(noise(rng), noise(rng));
  return residuals;
}

TEST(NormalWeight, WhiteNoiseGivesOneOverSigmaSquared) {
  const double sigma = 2e-3;  // 0.11°
  const NormalWeightEstimate estimate =
      EstimateNormalWeight(WhiteNoise(400, sigma, 3), kMinNormalSigmaRad, kMaxNormalWeight);
  ASSERT_TRUE(estimate.valid);
  EXPECT_NEAR(estimate.sigma_rad, sigma, 0.1 * sigma);
  EXPECT_LT(estimate.tau, 1.3);
  EXPECT_NEAR(estimate.weight * sigma * sigma, 1.0, 0.3);
}

TEST(NormalWeight, ConstantBiasCountsOnceForTheWholeSeries) {
  // A road 0.5° away from n_w for 60 keyframes: the 60 terms together must carry about the
  // information of one, not of 60.
  const int n = 60;
  std::vector<Eigen::Vector2d> residuals = WhiteNoise(n, 1e-4, 5);
  for (Eigen::Vector2d& r : residuals) r += Eigen::Vector2d(8.7e-3, -8.7e-3);
  const NormalWeightEstimate estimate =
      EstimateNormalWeight(residuals, kMinNormalSigmaRad, kMaxNormalWeight);
  ASSERT_TRUE(estimate.valid);
  EXPECT_GT(estimate.tau, 0.5 * n);
  EXPECT_LE(estimate.tau, n);
  const double total_information = n * estimate.weight;
  EXPECT_GT(total_information * 8.7e-3 * 8.7e-3, 0.5);
  EXPECT_LT(total_information * 8.7e-3 * 8.7e-3, 2.0);
}

TEST(NormalWeight, SlowDriftLowersTheWeightAgainstWhiteNoiseOfTheSameSize) {
  const int n = 100;
  std::vector<Eigen::Vector2d> drift(n);
  for (int k = 0; k < n; ++k) {
    drift[k] = 3e-3 * Eigen::Vector2d(std::sin(2.0 * M_PI * k / 80.0), std::cos(2.0 * M_PI * k / 80.0));
  }
  const NormalWeightEstimate slow = EstimateNormalWeight(drift, kMinNormalSigmaRad, kMaxNormalWeight);
  const NormalWeightEstimate white =
      EstimateNormalWeight(WhiteNoise(n, 3e-3, 9), kMinNormalSigmaRad, kMaxNormalWeight);
  ASSERT_TRUE(slow.valid && white.valid);
  EXPECT_GT(slow.tau, 5.0);
  EXPECT_LT(slow.weight, 0.2 * white.weight);
}

TEST(NormalWeight, FloorCapAndTooFewSamples) {
  const std::vector<Eigen::Vector2d> perfect(50, Eigen::Vector2d::Zero());
  const NormalWeightEstimate floor = EstimateNormalWeight(perfect, kMinNormalSigmaRad, kMaxNormalWeight);
  ASSERT_TRUE(floor.valid);
  EXPECT_DOUBLE_EQ(floor.sigma_rad, kMinNormalSigmaRad);
  EXPECT_LE(floor.weight, kMaxNormalWeight);
  EXPECT_GT(floor.weight, 0.9 * kMaxNormalWeight);
  const NormalWeightEstimate capped = EstimateNormalWeight(perfect, kMinNormalSigmaRad, 500.0);
  EXPECT_DOUBLE_EQ(capped.weight, 500.0);
  EXPECT_FALSE(EstimateNormalWeight(WhiteNoise(5, 1e-3, 1), kMinNormalSigmaRad, kMaxNormalWeight).valid);
}

TEST(NormalWeight, OutliersDoNotInflateSigma) {
  std::vector<Eigen::Vector2d> residuals = WhiteNoise(200, 1e-3, 11);
  for (int k = 0; k < 200; k += 20) residuals[k] = Eigen::Vector2d(0.2, -0.2);  // 5 % wild n_k
  const NormalWeightEstimate estimate =
      EstimateNormalWeight(residuals, kMinNormalSigmaRad, kMaxNormalWeight);
  EXPECT_NEAR(estimate.sigma_rad, 1e-3, 0.2e-3);
  EXPECT_LT(estimate.tau, 1.5);
}

TEST(NormalWeight, ResidualIsTheTiltAngle) {
  const Eigen::Vector3d n_w = Eigen::Vector3d::UnitZ();
  const double angle = 0.01;
  // A camera rotated by `angle` about x that measures the world normal exactly: zero residual.
  const Eigen::Matrix3d cam_from_world = Eigen::AngleAxisd(angle, Eigen::Vector3d::UnitX()).toRotationMatrix();
  EXPECT_NEAR(NormalResidual(cam_from_world, n_w, cam_from_world * n_w).norm(), 0.0, 1e-12);
  // The same camera measuring the normal as if it were not rotated: |r| = sin θ (the chord
  // projected on the tangent plane).
  EXPECT_NEAR(NormalResidual(cam_from_world, n_w, n_w).norm(), std::sin(angle), 1e-12);
  // The basis is n_w's: the same world error gives the same components for any camera yaw.
  const Eigen::Vector3d tilted_in_world = Eigen::AngleAxisd(angle, Eigen::Vector3d::UnitY()) * n_w;
  const Eigen::Matrix3d yawed = Eigen::AngleAxisd(1.0, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  const Eigen::Vector2d a = NormalResidual(Eigen::Matrix3d::Identity(), n_w, tilted_in_world);
  const Eigen::Vector2d b = NormalResidual(yawed, n_w, yawed * tilted_in_world);
  EXPECT_NEAR((a - b).norm(), 0.0, 1e-12);
}

TEST(NormalWeight, ModeNames) {
  EXPECT_EQ(ParseNormalWeightMode(ToString(NormalWeightMode::kAuto), "x"), NormalWeightMode::kAuto);
  EXPECT_EQ(ParseNormalWeightMode(ToString(NormalWeightMode::kFixed), "x"), NormalWeightMode::kFixed);
  try {
    ParseNormalWeightMode("adaptive", "config.json: field 'vo.normal_weight_mode'");
    FAIL() << "expected InputError";
  } catch (const InputError& error) {
    EXPECT_NE(std::string(error.what()).find("config.json: field 'vo.normal_weight_mode'"), std::string::npos);
    EXPECT_NE(std::string(error.what()).find("expected fixed or auto"), std::string::npos);
  }
}

}  // namespace
}  // namespace pavemap
