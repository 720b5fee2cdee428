#include "ba/cost_functions.h"

#include <ceres/gradient_checker.h>
#include <ceres/manifold.h>
#include <ceres/manifold_test_utils.h>
#include <ceres/problem.h>
#include <ceres/solver.h>
#include <ceres/sphere_manifold.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <memory>
#include <random>
#include <vector>

#include "ba/pose_parameterization.h"
#include "ba/schur_ordering.h"
#include "core/rigid3d.h"
#include "core/stereo_rig.h"

namespace pavemap {
namespace {

using ceres::Vector;
// The matchers EXPECT_THAT_MANIFOLD_INVARIANTS_HOLD expands to.
using ceres::HasCorrectMinusJacobianAt;
using ceres::HasCorrectPlusJacobianAt;
using ceres::HasCorrectRightMultiplyByPlusJacobianAt;
using ceres::MinusPlusIsIdentityAt;
using ceres::MinusPlusJacobianIsIdentityAt;
using ceres::PlusMinusIsIdentityAt;
using ceres::XMinusXIsZeroAt;
using ceres::XPlusZeroIsXAt;

Rigid3d SomeCamFromWorld() {
  const Eigen::Quaterniond rotation(Eigen::AngleAxisd(0.3, Eigen::Vector3d(0.2, -0.5, 1.0).normalized()));
  return Rigid3d(rotation, Eigen::Vector3d(0.4, -0.2, 1.5));
}

// Asserts the Jacobians of `cost` agree with numeric differentiation on the manifolds.
void ExpectGradientsCorrect(const ceres::CostFunction& cost,
                            const std::vector<const ceres::Manifold*>& manifolds,
                            const std::vector<const double*>& parameters) {
  ceres::NumericDiffOptions options;
  ceres::GradientChecker checker(&cost, &manifolds, options);
  ceres::GradientChecker::ProbeResults results;
  EXPECT_TRUE(checker.Probe(parameters.data(), 1e-7, &results)) << results.error_log;
  EXPECT_TRUE(results.return_value);
}

// As ExpectGradientsCorrect, but entry by entry against the block's largest entry: for a
// residual with structurally zero derivatives (the disparity does not change when the camera
// turns about its optical axis) the checker's relative error of a 1e-18 against a 1e-15 is
// ~1.
void ExpectGradientsCorrectAbsolute(const ceres::CostFunction& cost,
                                    const std::vector<const ceres::Manifold*>& manifolds,
                                    const std::vector<const double*>& parameters) {
  ceres::NumericDiffOptions options;
  ceres::GradientChecker checker(&cost, &manifolds, options);
  ceres::GradientChecker::ProbeResults results;
  checker.Probe(parameters.data(), 1e-7, &results);
  ASSERT_TRUE(results.return_value);
  ASSERT_EQ(results.local_jacobians.size(), parameters.size());
  for (size_t block = 0; block < parameters.size(); ++block) {
    const ceres::Matrix& analytic = results.local_jacobians[block];
    const ceres::Matrix& numeric = results.local_numeric_jacobians[block];
    const double scale = std::max(1.0, analytic.cwiseAbs().maxCoeff());
    EXPECT_LT((analytic - numeric).cwiseAbs().maxCoeff(), 1e-6 * scale) << "block " << block;
  }
}

TEST(StereoReprojectionCost, ZeroAtTruthAndMatchesStereoRig) {
  const StereoRig rig;
  Rigid3d cam_from_world = SomeCamFromWorld();
  const Eigen::Vector3d point_in_world(0.3, 0.5, 4.0);
  const Eigen::Vector3d measurement = rig.ProjectStereo(cam_from_world * point_in_world);
  // u_r = u_l − disparity: the right camera sits at +baseline along x.
  EXPECT_NEAR(measurement(0) - measurement(2),
              rig.DisparityFromDepth((cam_from_world * point_in_world).z()), 1e-9);

  StereoReprojectionCost functor(rig, measurement, 2.0);
  double residuals[3];
  ASSERT_TRUE(functor(Rotation(&cam_from_world), Translation(&cam_from_world),
                      point_in_world.data(), residuals));
  EXPECT_NEAR(residuals[0], 0.0, 1e-9);
  EXPECT_NEAR(residuals[1], 0.0, 1e-9);
  EXPECT_NEAR(residuals[2], 0.0, 1e-9);

  // A 1-px error in v appears whitened by the sqrt weight, in the v residual only.
  StereoReprojectionCost shifted(rig, measurement + Eigen::Vector3d(0, 1, 0), 2.0);
  ASSERT_TRUE(shifted(Rotation(&cam_from_world), Translation(&cam_from_world),
                      point_in_world.data(), residuals));
  EXPECT_NEAR(residuals[0], 0.0, 1e-9);
  EXPECT_NEAR(residuals[1], -2.0, 1e-9);
  EXPECT_NEAR(residuals[2], 0.0, 1e-9);
}

TEST(StereoReprojectionCost, RejectsPointBehindCamera) {
  const StereoRig rig;
  Rigid3d cam_from_world;
  const Eigen::Vector3d behind(0.0, 0.0, -2.0);
  StereoReprojectionCost functor(rig, Eigen::Vector3d(400, 200, 390));
  double residuals[3];
  EXPECT_FALSE(functor(Rotation(&cam_from_world), Translation(&cam_from_world), behind.data(),
                       residuals));
}

TEST(StereoReprojectionCost, GradientChecker) {
  const StereoRig rig;
  Rigid3d cam_from_world = SomeCamFromWorld();
  const Eigen::Vector3d point_in_world(0.3, 0.5, 4.0);
  // Off the optimum, so the Jacobian is probed with non-zero residuals.
  const Eigen::Vector3d measurement =
      rig.ProjectStereo(cam_from_world * point_in_world) + Eigen::Vector3d(3.0, -2.0, 1.5);
  std::unique_ptr<ceres::CostFunction> cost(
      StereoReprojectionCost::Create(rig, measurement, PyramidLevelSqrtWeight(2, 1.2)));
  ceres::EigenQuaternionManifold quaternion;
  ExpectGradientsCorrect(*cost, {&quaternion, nullptr, nullptr},
                         {Rotation(&cam_from_world), Translation(&cam_from_world),
                          point_in_world.data()});
}

// With a disparity weight w the third residual is w·(d − d_measured), d = u_l − u_r: an error
// common to u_l and u_r (the left corner's position) leaves it at zero, a disparity error is
// scaled by w, and the χ² helper the tests of tracking and BA use agrees with the functor.
TEST(StereoReprojectionCost, DisparityWeightedResidual) {
  const StereoRig rig;
  Rigid3d cam_from_world = SomeCamFromWorld();
  const Eigen::Vector3d point_in_world(0.3, 0.5, 4.0);
  const Eigen::Vector3d truth = rig.ProjectStereo(cam_from_world * point_in_world);
  constexpr double kSqrtWeight = 0.5, kDisparityWeight = 8.0;
  double residuals[3];

  // Left position off by 0.3 px in u_l and u_r alike: u_l residual only.
  StereoReprojectionCost common(rig, truth + Eigen::Vector3d(0.3, 0.0, 0.3), kSqrtWeight,
                                kDisparityWeight);
  ASSERT_TRUE(common(Rotation(&cam_from_world), Translation(&cam_from_world), point_in_world.data(),
                     residuals));
  EXPECT_NEAR(residuals[0], -0.15, 1e-9);
  EXPECT_NEAR(residuals[1], 0.0, 1e-9);
  EXPECT_NEAR(residuals[2], 0.0, 1e-9);
  // The residual (u_l, v, u_r) sees the same error twice.
  StereoReprojectionCost plain(rig, truth + Eigen::Vector3d(0.3, 0.0, 0.3), kSqrtWeight);
  ASSERT_TRUE(plain(Rotation(&cam_from_world), Translation(&cam_from_world), point_in_world.data(),
                    residuals));
  EXPECT_NEAR(residuals[2], -0.15, 1e-9);

  // Disparity measured 0.05 px too large (u_r 0.05 px too small): w·sqrt_weight·(−0.05).
  const Eigen::Vector3d measurement = truth + Eigen::Vector3d(0.0, 0.0, -0.05);
  StereoReprojectionCost disparity(rig, measurement, kSqrtWeight, kDisparityWeight);
  ASSERT_TRUE(disparity(Rotation(&cam_from_world), Translation(&cam_from_world),
                        point_in_world.data(), residuals));
  EXPECT_NEAR(residuals[0], 0.0, 1e-9);
  EXPECT_NEAR(residuals[2], -kSqrtWeight * kDisparityWeight * 0.05, 1e-9);
  EXPECT_NEAR(
      ReprojectionChiSquare(rig, measurement, true, cam_from_world * point_in_world, kSqrtWeight,
                            kDisparityWeight),
      residuals[0] * residuals[0] + residuals[1] * residuals[1] + residuals[2] * residuals[2],
      1e-12);

  // Jacobians, off the optimum, for the landmark, pose-only and camera-centre functors.
  const Eigen::Vector3d off = truth + Eigen::Vector3d(3.0, -2.0, 1.5);
  ceres::EigenQuaternionManifold quaternion;
  std::unique_ptr<ceres::CostFunction> full(
      StereoReprojectionCost::Create(rig, off, kSqrtWeight, kDisparityWeight));
  ExpectGradientsCorrectAbsolute(
      *full, {&quaternion, nullptr, nullptr},
      {Rotation(&cam_from_world), Translation(&cam_from_world), point_in_world.data()});
  std::unique_ptr<ceres::CostFunction> pose_only(StereoReprojectionPoseOnlyCost::Create(
      rig, off, point_in_world, kSqrtWeight, kDisparityWeight));
  ExpectGradientsCorrectAbsolute(*pose_only, {&quaternion, nullptr},
                                 {Rotation(&cam_from_world), Translation(&cam_from_world)});
  const Eigen::Vector3d centre = cam_from_world.Inverse().translation;
  std::unique_ptr<ceres::CostFunction> from_centre(
      ReprojectionFromCentreCost::CreateStereo(rig, off, kSqrtWeight, kDisparityWeight));
  ExpectGradientsCorrectAbsolute(*from_centre, {&quaternion, nullptr, nullptr},
                                 {Rotation(&cam_from_world), centre.data(), point_in_world.data()});
}

TEST(StereoReprojectionPoseOnlyCost, EqualsFullCostAndGradientChecker) {
  const StereoRig rig;
  Rigid3d cam_from_world = SomeCamFromWorld();
  const Eigen::Vector3d point_in_world(-0.7, 0.2, 3.0);
  const Eigen::Vector3d measurement(380.0, 250.0, 372.0);
  double full[3], pose_only[3];
  ASSERT_TRUE(StereoReprojectionCost(rig, measurement, 0.5)(
      Rotation(&cam_from_world), Translation(&cam_from_world), point_in_world.data(), full));
  ASSERT_TRUE(StereoReprojectionPoseOnlyCost(rig, measurement, point_in_world, 0.5)(
      Rotation(&cam_from_world), Translation(&cam_from_world), pose_only));
  for (int i = 0; i < 3; ++i) EXPECT_DOUBLE_EQ(full[i], pose_only[i]);

  std::unique_ptr<ceres::CostFunction> cost(
      StereoReprojectionPoseOnlyCost::Create(rig, measurement, point_in_world, 0.5));
  ceres::EigenQuaternionManifold quaternion;
  ExpectGradientsCorrect(*cost, {&quaternion, nullptr},
                         {Rotation(&cam_from_world), Translation(&cam_from_world)});
}

TEST(MonoReprojectionCost, MatchesStereoLeftResidualsAndGradientChecker) {
  const StereoRig rig;
  Rigid3d cam_from_world = SomeCamFromWorld();
  const Eigen::Vector3d point_in_world(0.1, -0.4, 5.0);
  const Eigen::Vector3d stereo(420.0, 210.0, 400.0);
  double stereo_residuals[3], mono_residuals[3];
  ASSERT_TRUE(StereoReprojectionCost(rig, stereo)(Rotation(&cam_from_world),
                                                  Translation(&cam_from_world),
                                                  point_in_world.data(), stereo_residuals));
  ASSERT_TRUE(MonoReprojectionCost(rig, stereo.head<2>())(
      Rotation(&cam_from_world), Translation(&cam_from_world), point_in_world.data(),
      mono_residuals));
  EXPECT_DOUBLE_EQ(stereo_residuals[0], mono_residuals[0]);
  EXPECT_DOUBLE_EQ(stereo_residuals[1], mono_residuals[1]);
  EXPECT_EQ(mono_residuals[2], 0.0);  // the padding row (uniform Schur blocks)

  ceres::EigenQuaternionManifold quaternion;
  std::unique_ptr<ceres::CostFunction> cost(
      MonoReprojectionCost::Create(rig, stereo.head<2>(), 0.8));
  ExpectGradientsCorrect(
      *cost, {&quaternion, nullptr, nullptr},
      {Rotation(&cam_from_world), Translation(&cam_from_world), point_in_world.data()});
  std::unique_ptr<ceres::CostFunction> pose_only(
      MonoReprojectionPoseOnlyCost::Create(rig, stereo.head<2>(), point_in_world, 0.8));
  ExpectGradientsCorrect(*pose_only, {&quaternion, nullptr},
                         {Rotation(&cam_from_world), Translation(&cam_from_world)});
}

TEST(ReprojectionFromCentreCost, MatchesTheTranslationLayoutAndGradientChecker) {
  const StereoRig rig;
  Rigid3d cam_from_world = SomeCamFromWorld();
  RotationAndCentre rotation_and_centre(cam_from_world);
  EXPECT_TRUE((cam_from_world * rotation_and_centre.centre_in_world).isZero(1e-12));
  const Eigen::Vector3d point_in_world(0.1, -0.4, 5.0);
  const Eigen::Vector3d stereo(420.0, 210.0, 400.0);
  double expected[3], residuals[3];
  ASSERT_TRUE(StereoReprojectionCost(rig, stereo, 0.7)(Rotation(&cam_from_world),
                                                       Translation(&cam_from_world),
                                                       point_in_world.data(), expected));
  ASSERT_TRUE(ReprojectionFromCentreCost(rig, stereo, true, 0.7)(
      Rotation(&rotation_and_centre), Centre(&rotation_and_centre), point_in_world.data(),
      residuals));
  for (int i = 0; i < 3; ++i) EXPECT_NEAR(residuals[i], expected[i], 1e-9);
  ASSERT_TRUE(MonoReprojectionCost(rig, stereo.head<2>(), 0.7)(
      Rotation(&cam_from_world), Translation(&cam_from_world), point_in_world.data(),
      expected));
  ASSERT_TRUE(ReprojectionFromCentreCost(rig, stereo, false, 0.7)(
      Rotation(&rotation_and_centre), Centre(&rotation_and_centre), point_in_world.data(),
      residuals));
  for (int i = 0; i < 2; ++i) EXPECT_NEAR(residuals[i], expected[i], 1e-9);
  EXPECT_EQ(residuals[2], 0.0);

  ceres::EigenQuaternionManifold quaternion;
  for (const bool has_right : {true, false}) {
    std::unique_ptr<ceres::CostFunction> cost(
        has_right ? ReprojectionFromCentreCost::CreateStereo(rig, stereo, 0.8)
                  : ReprojectionFromCentreCost::CreateMono(rig, stereo.head<2>(), 0.8));
    ExpectGradientsCorrect(*cost, {&quaternion, nullptr, nullptr},
                           {Rotation(&rotation_and_centre), Centre(&rotation_and_centre),
                            point_in_world.data()});
  }
}

// The analytic Jacobians of the Create functions against Ceres' automatic differentiation
// of the functors they stand for, in the ambient (4-coefficient) quaternion, which Ceres
// hands a cost function slightly off unit length between steps: the residuals to the bit,
// every Jacobian entry to 1e-12 of its block's largest.
void ExpectSameAsAutoDiff(const ceres::CostFunction& analytic, const ceres::CostFunction& autodiff,
                          const std::vector<const double*>& parameters) {
  ASSERT_EQ(analytic.num_residuals(), autodiff.num_residuals());
  ASSERT_EQ(analytic.parameter_block_sizes(), autodiff.parameter_block_sizes());
  const int rows = analytic.num_residuals();
  const std::vector<int32_t>& sizes = analytic.parameter_block_sizes();
  std::vector<std::vector<double>> jacobians_a, jacobians_b;
  std::vector<double*> pointers_a, pointers_b;
  for (int size : sizes) {
    jacobians_a.emplace_back(rows * size);
    jacobians_b.emplace_back(rows * size);
  }
  for (size_t block = 0; block < sizes.size(); ++block) {
    pointers_a.push_back(jacobians_a[block].data());
    pointers_b.push_back(jacobians_b[block].data());
  }
  double residuals_a[3], residuals_b[3], residuals_only[3];
  ASSERT_TRUE(analytic.Evaluate(parameters.data(), residuals_a, pointers_a.data()));
  ASSERT_TRUE(autodiff.Evaluate(parameters.data(), residuals_b, pointers_b.data()));
  ASSERT_TRUE(analytic.Evaluate(parameters.data(), residuals_only, nullptr));
  for (int r = 0; r < rows; ++r) {
    EXPECT_EQ(residuals_a[r], residuals_b[r]);
    EXPECT_EQ(residuals_only[r], residuals_b[r]);
  }
  for (size_t block = 0; block < sizes.size(); ++block) {
    double scale = 0.0;
    for (double x : jacobians_b[block]) scale = std::max(scale, std::abs(x));
    for (size_t i = 0; i < jacobians_b[block].size(); ++i) {
      EXPECT_NEAR(jacobians_a[block][i], jacobians_b[block][i], 1e-12 * std::max(1.0, scale))
          << "block " << block << " entry " << i;
    }
  }
}

TEST(AnalyticReprojectionCost, EqualsAutomaticDifferentiationOfTheFunctors) {
  const StereoRig rig;
  std::mt19937 random(5);
  std::uniform_real_distribution<double> uniform(-1.0, 1.0);
  for (int trial = 0; trial < 20; ++trial) {
    // A rotation a little off unit length, a camera and a point in front of it.
    const Eigen::Vector3d axis =
        Eigen::Vector3d(uniform(random), uniform(random), 1.0).normalized();
    Eigen::Quaterniond rotation(Eigen::AngleAxisd(0.5 * uniform(random), axis));
    rotation.coeffs() *= 1.0 + 1e-3 * uniform(random);
    const Eigen::Vector3d translation(uniform(random), uniform(random), uniform(random));
    const Rigid3d cam_from_world(rotation.normalized(), translation);
    const Eigen::Vector3d point_in_world =
        cam_from_world.Inverse() *
        Eigen::Vector3d(2.0 * uniform(random), 1.5 * uniform(random), 4.0 + 2.0 * uniform(random));
    const Eigen::Vector3d centre = -(rotation.normalized().conjugate() * translation);
    const Eigen::Vector3d measurement =
        rig.ProjectStereo(cam_from_world * point_in_world) +
        Eigen::Vector3d(uniform(random), uniform(random), uniform(random));
    const Eigen::Vector2d left = measurement.head<2>();
    const double sqrt_weight = PyramidLevelSqrtWeight(trial % 4, 1.2);
    const double disparity_weight = trial % 2 == 0 ? 0.0 : 7.0;
    const double* q = rotation.coeffs().data();
    const std::vector<const double*> full = {q, translation.data(), point_in_world.data()};
    const std::vector<const double*> pose_only = {q, translation.data()};
    const std::vector<const double*> from_centre = {q, centre.data(), point_in_world.data()};
    using ceres::AutoDiffCostFunction;
    ExpectSameAsAutoDiff(
        *std::unique_ptr<ceres::CostFunction>(
            StereoReprojectionCost::Create(rig, measurement, sqrt_weight, disparity_weight)),
        AutoDiffCostFunction<StereoReprojectionCost, 3, 4, 3, 3>(
            new StereoReprojectionCost(rig, measurement, sqrt_weight, disparity_weight)),
        full);
    ExpectSameAsAutoDiff(
        *std::unique_ptr<ceres::CostFunction>(StereoReprojectionPoseOnlyCost::Create(
            rig, measurement, point_in_world, sqrt_weight, disparity_weight)),
        AutoDiffCostFunction<StereoReprojectionPoseOnlyCost, 3, 4, 3>(
            new StereoReprojectionPoseOnlyCost(rig, measurement, point_in_world, sqrt_weight,
                                               disparity_weight)),
        pose_only);
    ExpectSameAsAutoDiff(
        *std::unique_ptr<ceres::CostFunction>(MonoReprojectionCost::Create(rig, left, sqrt_weight)),
        AutoDiffCostFunction<MonoReprojectionCost, 3, 4, 3, 3>(
            new MonoReprojectionCost(rig, left, sqrt_weight)),
        full);
    ExpectSameAsAutoDiff(
        *std::unique_ptr<ceres::CostFunction>(
            MonoReprojectionPoseOnlyCost::Create(rig, left, point_in_world, sqrt_weight)),
        AutoDiffCostFunction<MonoReprojectionPoseOnlyCost, 2, 4, 3>(
            new MonoReprojectionPoseOnlyCost(rig, left, point_in_world, sqrt_weight)),
        pose_only);
    ExpectSameAsAutoDiff(
        *std::unique_ptr<ceres::CostFunction>(ReprojectionFromCentreCost::CreateStereo(
            rig, measurement, sqrt_weight, disparity_weight)),
        AutoDiffCostFunction<ReprojectionFromCentreCost, 3, 4, 3, 3>(new ReprojectionFromCentreCost(
            rig, measurement, true, sqrt_weight, disparity_weight)),
        from_centre);
    ExpectSameAsAutoDiff(
        *std::unique_ptr<ceres::CostFunction>(
            ReprojectionFromCentreCost::CreateMono(rig, left, sqrt_weight)),
        AutoDiffCostFunction<ReprojectionFromCentreCost, 3, 4, 3, 3>(new ReprojectionFromCentreCost(
            rig, Eigen::Vector3d(left.x(), left.y(), 0.0), false, sqrt_weight)),
        from_centre);
  }
}

TEST(AnalyticReprojectionCost, RejectsPointsBehindTheCamera) {
  const StereoRig rig;
  const Eigen::Quaterniond rotation = Eigen::Quaterniond::Identity();
  const Eigen::Vector3d translation = Eigen::Vector3d::Zero();
  const Eigen::Vector3d behind(0.1, 0.2, -3.0);
  const std::vector<const double*> full = {rotation.coeffs().data(), translation.data(),
                                           behind.data()};
  double residuals[3];
  const std::unique_ptr<ceres::CostFunction> stereo(
      StereoReprojectionCost::Create(rig, Eigen::Vector3d(400, 200, 390)));
  EXPECT_FALSE(stereo->Evaluate(full.data(), residuals, nullptr));
  const std::unique_ptr<ceres::CostFunction> pose_only(
      MonoReprojectionPoseOnlyCost::Create(rig, Eigen::Vector2d(400, 200), behind));
  EXPECT_FALSE(pose_only->Evaluate(full.data(), residuals, nullptr));
  const std::unique_ptr<ceres::CostFunction> from_centre(
      ReprojectionFromCentreCost::CreateMono(rig, Eigen::Vector2d(400, 200)));
  EXPECT_FALSE(from_centre->Evaluate(full.data(), residuals, nullptr));
}

TEST(TangentBasis, OrthonormalAndOrthogonalToNormal) {
  std::mt19937 rng(7);
  std::normal_distribution<double> gauss;
  for (int trial = 0; trial < 50; ++trial) {
    const Eigen::Vector3d n = Eigen::Vector3d(gauss(rng), gauss(rng), gauss(rng)).normalized();
    const Eigen::Matrix<double, 2, 3> basis = TangentBasis(n);
    EXPECT_TRUE((basis * basis.transpose()).isApprox(Eigen::Matrix2d::Identity(), 1e-12));
    EXPECT_NEAR((basis * n).norm(), 0.0, 1e-12);
  }
  // The axes themselves (v must not be parallel to n).
  for (int axis = 0; axis < 3; ++axis) {
    const Eigen::Matrix<double, 2, 3> basis = TangentBasis(Eigen::Vector3d::Unit(axis));
    EXPECT_TRUE(basis.allFinite());
    EXPECT_NEAR((basis * Eigen::Vector3d::Unit(axis)).norm(), 0.0, 1e-12);
  }
}

TEST(GroundNormalCost, ZeroWhenAlignedAndMeasuresTiltAngle) {
  // Camera looking straight down at level ground: z_cam = −z_world, so the up normal
  // (0, 0, 1) in the world is (0, 0, −1) in the camera (pointing toward the camera).
  const Eigen::Quaterniond cam_from_world_rotation(
      Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitX()));
  Eigen::Vector3d normal_in_world(0, 0, 1);
  const Eigen::Vector3d normal_in_cam = cam_from_world_rotation * normal_in_world;
  GroundNormalCost functor(normal_in_cam);
  double residuals[2];
  ASSERT_TRUE(functor(cam_from_world_rotation.coeffs().data(), normal_in_world.data(), residuals));
  EXPECT_NEAR(residuals[0], 0.0, 1e-12);
  EXPECT_NEAR(residuals[1], 0.0, 1e-12);

  // A roll error of θ moves R n_w by 2 sin(θ/2) along the tangent plane's arc; the projected
  // residual has norm sin θ. n_w need not be unit (it is normalised inside).
  const double theta = 0.05;
  const Eigen::Quaterniond rolled =
      Eigen::AngleAxisd(theta, Eigen::Vector3d::UnitZ()) *
      Eigen::AngleAxisd(theta, Eigen::Vector3d::UnitX()) * cam_from_world_rotation;
  Eigen::Vector3d scaled_normal = 3.0 * normal_in_world;
  ASSERT_TRUE(functor(rolled.coeffs().data(), scaled_normal.data(), residuals));
  EXPECT_NEAR(Eigen::Vector2d(residuals[0], residuals[1]).norm(), std::sin(theta), 1e-12);
  // Yaw about the normal itself is unobservable: zero residual.
  const Eigen::Quaterniond yawed =
      Eigen::AngleAxisd(0.4, normal_in_cam) * cam_from_world_rotation;
  ASSERT_TRUE(functor(yawed.coeffs().data(), normal_in_world.data(), residuals));
  EXPECT_NEAR(Eigen::Vector2d(residuals[0], residuals[1]).norm(), 0.0, 1e-12);
}

TEST(GroundNormalCost, GradientChecker) {
  Rigid3d cam_from_world = SomeCamFromWorld();
  Eigen::Vector3d normal_in_world = Eigen::Vector3d(0.1, -0.05, 1.0).normalized();
  const Eigen::Vector3d normal_in_cam = Eigen::Vector3d(0.2, 0.1, -1.0).normalized();
  std::unique_ptr<ceres::CostFunction> cost(GroundNormalCost::Create(normal_in_cam, 3.0));
  ceres::EigenQuaternionManifold quaternion;
  ceres::SphereManifold<3> sphere;
  ExpectGradientsCorrect(*cost, {&quaternion, &sphere},
                         {Rotation(&cam_from_world), normal_in_world.data()});
}

TEST(GroundNormalFixedWorldCost, EqualsFullCostAndGradientChecker) {
  Rigid3d cam_from_world = SomeCamFromWorld();
  Eigen::Vector3d normal_in_world = Eigen::Vector3d(0.1, -0.05, 1.0).normalized();
  const Eigen::Vector3d normal_in_cam = Eigen::Vector3d(0.2, 0.1, -1.0);
  double full[2], fixed[2];
  ASSERT_TRUE(GroundNormalCost(normal_in_cam, 2.0)(Rotation(&cam_from_world),
                                                   normal_in_world.data(), full));
  ASSERT_TRUE(GroundNormalFixedWorldCost(normal_in_cam, normal_in_world, 2.0)(
      Rotation(&cam_from_world), fixed));
  EXPECT_NEAR(full[0], fixed[0], 1e-15);
  EXPECT_NEAR(full[1], fixed[1], 1e-15);

  std::unique_ptr<ceres::CostFunction> cost(
      GroundNormalFixedWorldCost::Create(normal_in_cam, normal_in_world, 2.0));
  ceres::EigenQuaternionManifold quaternion;
  ExpectGradientsCorrect(*cost, {&quaternion}, {Rotation(&cam_from_world)});
}

TEST(Manifolds, QuaternionInvariantsHold) {
  ceres::EigenQuaternionManifold manifold;
  std::mt19937 rng(11);
  std::normal_distribution<double> gauss;
  for (int trial = 0; trial < 10; ++trial) {
    Vector x(4), y(4), delta(3);
    for (int i = 0; i < 4; ++i) {
      x(i) = gauss(rng);
      y(i) = gauss(rng);
    }
    x.normalize();
    y.normalize();
    for (int i = 0; i < 3; ++i) delta(i) = 0.3 * gauss(rng);
    EXPECT_THAT_MANIFOLD_INVARIANTS_HOLD(manifold, x, delta, y, 1e-9);
  }
}

TEST(Manifolds, SphereInvariantsHold) {
  ceres::SphereManifold<3> manifold;
  std::mt19937 rng(13);
  std::normal_distribution<double> gauss;
  for (int trial = 0; trial < 10; ++trial) {
    Vector x(3), y(3), delta(2);
    for (int i = 0; i < 3; ++i) {
      x(i) = gauss(rng);
      y(i) = gauss(rng);
    }
    x.normalize();
    y.normalize();
    for (int i = 0; i < 2; ++i) delta(i) = 0.3 * gauss(rng);
    EXPECT_THAT_MANIFOLD_INVARIANTS_HOLD(manifold, x, delta, y, 1e-9);
  }
}

TEST(LandmarksFirstOrdering, EliminatesTheLandmarksAndPutsTheLastBlocksLast) {
  const StereoRig rig;
  Rigid3d cam_from_world = SomeCamFromWorld();
  Eigen::Vector3d points[2] = {Eigen::Vector3d(0.1, -0.4, 5.0), Eigen::Vector3d(-0.3, 0.2, 4.0)};
  Eigen::Vector3d normal_in_world(0.0, 0.0, -1.0);
  ceres::Problem problem;
  AddPoseParameterBlocks(&problem, &cam_from_world);
  for (Eigen::Vector3d& point : points) {
    const Eigen::Vector3d measurement = rig.ProjectStereo(cam_from_world * point);
    problem.AddResidualBlock(StereoReprojectionCost::Create(rig, measurement), nullptr,
                             Rotation(&cam_from_world), Translation(&cam_from_world),
                             point.data());
  }
  AddUnitVectorParameterBlock(&problem, &normal_in_world);
  problem.AddResidualBlock(GroundNormalCost::Create(Eigen::Vector3d(0.0, 0.1, -1.0)), nullptr,
                           Rotation(&cam_from_world), normal_in_world.data());
  const std::vector<double*> landmarks = {points[0].data(), points[1].data()};
  const auto ordering = LandmarksFirstOrdering(problem, landmarks, {normal_in_world.data()});
  ASSERT_NE(ordering, nullptr);
  EXPECT_EQ(ordering->NumElements(), problem.NumParameterBlocks());
  EXPECT_EQ(ordering->GroupId(points[0].data()), 0);
  EXPECT_EQ(ordering->GroupId(points[1].data()), 0);
  EXPECT_EQ(ordering->GroupId(Rotation(&cam_from_world)), 1);
  EXPECT_EQ(ordering->GroupId(Translation(&cam_from_world)), 1);
  EXPECT_EQ(ordering->GroupId(normal_in_world.data()), 2);
  // No free landmark: nothing to eliminate by hand, Ceres chooses.
  for (Eigen::Vector3d& point : points) problem.SetParameterBlockConstant(point.data());
  EXPECT_EQ(LandmarksFirstOrdering(problem, landmarks), nullptr);
}

TEST(PoseParameterization, PoseOnlySolveRecoversPerturbedPose) {
  const StereoRig rig;
  const Rigid3d truth = SomeCamFromWorld();
  const Rigid3d world_from_cam = truth.Inverse();
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> uniform(-1.0, 1.0);
  std::vector<Eigen::Vector3d> points;
  for (int i = 0; i < 40; ++i) {
    points.push_back(world_from_cam *
                     Eigen::Vector3d(2.0 * uniform(rng), 1.0 * uniform(rng), 4.0 + uniform(rng)));
  }
  Rigid3d estimate(Eigen::AngleAxisd(0.03, Eigen::Vector3d(1, 1, 0).normalized()) * truth.rotation,
                   truth.translation + Eigen::Vector3d(0.05, -0.04, 0.03));
  ceres::Problem problem;
  AddPoseParameterBlocks(&problem, &estimate);
  for (const Eigen::Vector3d& point : points) {
    problem.AddResidualBlock(
        StereoReprojectionPoseOnlyCost::Create(rig, rig.ProjectStereo(truth * point), point),
        nullptr, Rotation(&estimate), Translation(&estimate));
  }
  ceres::Solver::Options options;
  options.max_num_iterations = 50;
  ceres::Solver::Summary summary;
  ceres::Solve(options, &problem, &summary);
  EXPECT_LT(RotationAngleBetween(estimate.rotation, truth.rotation), 1e-8);
  EXPECT_LT((estimate.translation - truth.translation).norm(), 1e-8);
  EXPECT_NEAR(estimate.rotation.norm(), 1.0, 1e-12);
}

}  // namespace
}  // namespace pavemap
