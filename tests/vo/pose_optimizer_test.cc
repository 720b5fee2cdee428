#include "vo/pose_optimizer.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

namespace pavemap {
namespace {

constexpr double kDeg = M_PI / 180.0;

// Roll/pitch error of a pose = the angle between where it puts the world normal and the
// measured normal; yaw does not move the normal.
double TiltErrorDeg(const Rigid3d& cam_from_world, const Eigen::Vector3d& normal_in_world,
                    const Eigen::Vector3d& normal_in_cam) {
  const Eigen::Vector3d predicted = cam_from_world.rotation * normal_in_world;
  return std::acos(std::min(1.0, predicted.normalized().dot(normal_in_cam.normalized()))) / kDeg;
}

TEST(PoseOptimizerTest, NormalFactorAloneRestoresRollAndPitch) {
  StereoRig rig;
  const Rigid3d truth(Eigen::Quaterniond(Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitY())),
                      Eigen::Vector3d(0.1, -0.2, 3.0));
  const Eigen::Vector3d normal_in_world(0, 0, -1);
  FrameGroundNormal ground;
  ground.valid = true;
  ground.normal_in_cam = truth.rotation * normal_in_world;
  // Inject 2° and 1.5° about the camera's x and y axes (roll/pitch relative to the ground).
  const Eigen::Quaterniond error =
      Eigen::AngleAxisd(2.0 * kDeg, Eigen::Vector3d::UnitX()) *
      Eigen::AngleAxisd(1.5 * kDeg, Eigen::Vector3d::UnitY());
  Rigid3d perturbed(error * truth.rotation, truth.translation);
  ASSERT_GT(TiltErrorDeg(perturbed, normal_in_world, ground.normal_in_cam), 2.0);

  PoseOptimizerOptions options;
  options.normal_weight = 100.0;
  std::vector<bool> inliers;
  const PoseOptimizationResult result =
      OptimizePose(rig, {}, &ground, normal_in_world, options, &perturbed, &inliers);
  EXPECT_TRUE(result.used_normal);
  EXPECT_LT(TiltErrorDeg(perturbed, normal_in_world, ground.normal_in_cam), 1e-4);
  // Translation is untouched without reprojection terms.
  EXPECT_LT((perturbed.translation - truth.translation).norm(), 1e-12);

  // With λ = 0 nothing moves.
  Rigid3d untouched(error * truth.rotation, truth.translation);
  options.normal_weight = 0.0;
  OptimizePose(rig, {}, &ground, normal_in_world, options, &untouched, &inliers);
  EXPECT_GT(TiltErrorDeg(untouched, normal_in_world, ground.normal_in_cam), 2.0);
}

std::vector<PoseObservation> PlanarObservations(const StereoRig& rig, const Rigid3d& truth,
                                                int count, double noise_px, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(20, rig.width - 20);
  std::uniform_real_distribution<double> v(20, rig.height - 20);
  std::normal_distribution<double> noise(0.0, noise_px);
  std::vector<PoseObservation> observations;
  const Rigid3d world_from_cam = truth.Inverse();
  for (int i = 0; i < count; ++i) {
    // A point on the ground 3 m below the camera (world z = 0 plane seen by a nadir camera).
    const Eigen::Vector3d ray((u(rng) - rig.cx) / rig.fx, (v(rng) - rig.cy) / rig.fy, 1.0);
    const Eigen::Vector3d point_in_cam = ray * 3.0;
    PoseObservation observation;
    observation.point_in_world = world_from_cam * point_in_cam;
    observation.measurement = rig.ProjectStereo(point_in_cam) +
                              Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
    observations.push_back(observation);
  }
  return observations;
}

TEST(PoseOptimizerTest, RecoversPoseAndRejectsOutliers) {
  StereoRig rig;
  const Rigid3d truth(Eigen::Quaterniond(Eigen::AngleAxisd(0.1, Eigen::Vector3d(1, 2, 3).normalized())),
                      Eigen::Vector3d(0.5, 0.2, -0.1));
  std::vector<PoseObservation> observations = PlanarObservations(rig, truth, 300, 0.3, 3);
  // 10 % gross outliers.
  for (int i = 0; i < 30; ++i) observations[i * 10].measurement += Eigen::Vector3d(25, -18, 25);
  Rigid3d estimate(Eigen::Quaterniond(Eigen::AngleAxisd(0.02, Eigen::Vector3d::UnitX())) *
                       truth.rotation,
                   truth.translation + Eigen::Vector3d(0.05, -0.04, 0.03));
  std::vector<bool> inliers;
  const PoseOptimizationResult result =
      OptimizePose(rig, observations, nullptr, Eigen::Vector3d(0, 0, -1), PoseOptimizerOptions{},
                   &estimate, &inliers);
  EXPECT_FALSE(result.used_normal);
  for (int i = 0; i < 30; ++i) EXPECT_FALSE(inliers[i * 10]) << i;
  EXPECT_GE(result.num_inliers, 250);
  EXPECT_LT((estimate.Inverse().translation - truth.Inverse().translation).norm(), 0.01);
  EXPECT_LT(RotationAngleBetween(estimate.rotation, truth.rotation) / kDeg, 0.05);
}

TEST(PoseOptimizerTest, NormalFactorReducesTiltErrorOfNoisyPlanarPose) {
  // Few, noisy stereo points on a plane: rotation about the image axes trades against
  // translation, so the reprojection terms alone leave a tilt error; an accurate normal
  // (weighted accordingly, λ ≈ 1 / σ_n²) removes most of it.
  StereoRig rig;
  const Rigid3d truth(Eigen::Quaterniond::Identity(), Eigen::Vector3d::Zero());
  const Eigen::Vector3d normal_in_world(0, 0, -1);
  FrameGroundNormal ground;
  ground.valid = true;
  ground.normal_in_cam = normal_in_world;
  double error_without = 0.0;
  double error_with = 0.0;
  for (unsigned seed = 0; seed < 10; ++seed) {
    const std::vector<PoseObservation> observations = PlanarObservations(rig, truth, 40, 1.0, seed);
    for (double lambda : {0.0, 1e6}) {
      Rigid3d estimate = truth;
      PoseOptimizerOptions options;
      options.normal_weight = lambda;
      std::vector<bool> inliers;
      OptimizePose(rig, observations, &ground, normal_in_world, options, &estimate, &inliers);
      const double tilt = TiltErrorDeg(estimate, normal_in_world, ground.normal_in_cam);
      (lambda > 0 ? error_with : error_without) += tilt / 10.0;
    }
  }
  EXPECT_LT(error_with, 0.5 * error_without) << "without " << error_without << "°, with "
                                              << error_with << "°";
}

}  // namespace
}  // namespace pavemap
