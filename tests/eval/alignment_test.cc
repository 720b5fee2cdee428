#include "eval/alignment.h"

#include <gtest/gtest.h>

#include <random>

#include "core/error.h"
#include "eval/reference.h"
#include "eval/trajectory_metrics.h"
#include "synthetic_trajectories.h"

namespace pavemap {
namespace {

std::vector<Eigen::Vector3d> Positions(const std::vector<StampedPose>& poses) {
  std::vector<Eigen::Vector3d> points;
  for (const StampedPose& p : poses) points.push_back(p.pose.translation);
  return points;
}

Eigen::Quaterniond RandomRotation(std::mt19937* rng) {
  std::normal_distribution<double> normal(0.0, 1.0);
  return Eigen::Quaterniond(normal(*rng), normal(*rng), normal(*rng), normal(*rng)).normalized();
}

// evo's test: a random Sim(3) with scale 1.234 applied to a trajectory is recovered exactly.
TEST(AlignmentTest, RecoversRandomSim3WithScale1234) {
  std::mt19937 rng(42);
  const std::vector<StampedPose> estimate = testing::MakeFlight(60.0, 10.0);
  const Eigen::Quaterniond rotation = RandomRotation(&rng);
  const Eigen::Vector3d translation(123.4, -56.7, 8.9);
  const std::vector<StampedPose> reference =
      testing::TransformTrajectory(estimate, 1.234, rotation, translation);
  const PointAlignment fit =
      AlignPoints(Positions(estimate), Positions(reference), AlignmentType::kSim3, "test");
  const Sim3d& s = fit.target_from_source;
  EXPECT_NEAR(s.scale, 1.234, 1e-9);
  EXPECT_LT(RotationAngleBetween(s.rotation, rotation), 1e-9);
  EXPECT_LT((s.translation - translation).norm(), 1e-9);
  EXPECT_LT(fit.rms_residual_m, 1e-9);
  EXPECT_EQ(fit.num_points, static_cast<int>(estimate.size()));

  // Through the full evaluation: every ATE vanishes.
  ReferenceTrajectory ref;
  ref.poses = reference;
  ref.has_orientation = true;
  ref.source = "reference";
  EvalOptions options;
  options.alignment = AlignmentType::kSim3;
  const EstimateEvaluation e = EvaluateEstimate(estimate, "est", "est", ref, options);
  EXPECT_LT(e.ate_3d.max, 1e-9);
  EXPECT_LT(e.rde_stats.max, 1e-9);
  EXPECT_LT(e.rpe_translation.max, 1e-9);
  EXPECT_NEAR(e.fit.target_from_source.scale, 1.234, 1e-9);
}

TEST(AlignmentTest, Se3KeepsUnitScaleAndRecoversRigidTransform) {
  std::mt19937 rng(7);
  const std::vector<StampedPose> estimate = testing::MakeFlight(60.0, 10.0);
  const Eigen::Quaterniond rotation = RandomRotation(&rng);
  const Eigen::Vector3d translation(-3.0, 4.0, 5.0);
  const std::vector<StampedPose> reference =
      testing::TransformTrajectory(estimate, 1.0, rotation, translation);
  const PointAlignment fit =
      AlignPoints(Positions(estimate), Positions(reference), AlignmentType::kSe3, "test");
  EXPECT_EQ(fit.target_from_source.scale, 1.0);
  EXPECT_LT(RotationAngleBetween(fit.target_from_source.rotation, rotation), 1e-9);
  EXPECT_LT((fit.target_from_source.translation - translation).norm(), 1e-9);
}

// GPS-like noise (σ = 1 m horizontal, 1.5 m vertical, as the paper's ±1 m receiver) on 10 Hz
// samples of a 120 s flight: the fitted transform is within a few standard errors of the
// truth. The standard error of the centroid is σ/√N ≈ 0.03 m and of the rotation about an
// axis ≈ σ/(√N · spread) with spreads of tens of metres.
TEST(AlignmentTest, GpsLikeNoiseRecoversTransformWithinExpectedError) {
  std::mt19937 rng(3);
  const std::vector<StampedPose> truth_enu = testing::MakeFlight(120.0, 30.0);
  const Eigen::Quaterniond world_from_enu_rotation = RandomRotation(&rng);
  const Sim3d enu_from_world_true = Sim3d::FromRigid3d(
      Rigid3d(world_from_enu_rotation, Eigen::Vector3d(10.0, -20.0, 3.0)).Inverse());
  // The estimate lives in the odometry world frame: truth mapped by world_from_enu.
  const Sim3d world_from_enu = enu_from_world_true.Inverse();
  const std::vector<StampedPose> estimate = testing::TransformTrajectory(
      truth_enu, 1.0, world_from_enu.rotation, world_from_enu.translation);
  ReferenceTrajectory gps;
  gps.poses = testing::GpsLike(truth_enu, 3, 1.0, 1.5, 11);
  gps.is_enu = true;
  gps.source = "gps";
  const int n = static_cast<int>(gps.poses.size());
  ASSERT_EQ(n, 1201);

  EvalOptions options;
  const PointAlignment fit = AlignTrajectoryToReference(estimate, gps, options);
  const Sim3d& s = fit.target_from_source;
  EXPECT_EQ(fit.num_points, n);
  // Per ENU axis a, the rotation is observed through the other two axes b, c: a small turn θ
  // about a moves c by θ·b and b by −θ·c, so its standard error is
  // 1 / sqrt(N (var_b / σ_c² + var_c / σ_b²)). Each component of the error must be within 4 σ.
  const Eigen::Vector3d sigma(1.0, 1.0, 1.5);
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const StampedPose& p : gps.poses) mean += p.pose.translation / n;
  Eigen::Vector3d variance = Eigen::Vector3d::Zero();
  for (const StampedPose& p : gps.poses) {
    variance += (p.pose.translation - mean).cwiseAbs2() / n;
  }
  const Eigen::AngleAxisd rotation_error(s.rotation * enu_from_world_true.rotation.conjugate());
  const Eigen::Vector3d error_vector = rotation_error.angle() * rotation_error.axis();
  for (int a = 0; a < 3; ++a) {
    const int b = (a + 1) % 3;
    const int c = (a + 2) % 3;
    const double standard_error =
        1.0 / std::sqrt(n * (variance(b) / (sigma(c) * sigma(c)) +
                             variance(c) / (sigma(b) * sigma(b))));
    EXPECT_LT(std::abs(error_vector(a)), 4.0 * standard_error) << "axis " << a;
  }
  // Compare where it matters: the mapped trajectory against the truth, worst sample.
  double worst = 0.0;
  for (size_t k = 0; k < estimate.size(); ++k) {
    worst = std::max(worst, (s * estimate[k].pose.translation - truth_enu[k].pose.translation)
                                .norm());
  }
  EXPECT_LT(worst, 0.5) << "m";
  // And the ATE is the noise itself: horizontal RMSE ≈ σ·√2, vertical ≈ 1.5.
  const EstimateEvaluation e = EvaluateEstimate(estimate, "est", "est", gps, options);
  EXPECT_NEAR(e.ate_horizontal.rmse, std::sqrt(2.0), 0.1);
  EXPECT_NEAR(e.ate_vertical.rmse, 1.5, 0.1);
  EXPECT_FALSE(e.has_rpe);  // GPS has no orientation
}

TEST(AlignmentTest, DegenerateInputIsAClearError) {
  const std::vector<Eigen::Vector3d> two = {{0, 0, 0}, {1, 0, 0}};
  EXPECT_THROW(AlignPoints(two, two, AlignmentType::kSe3, "test"), InputError);
  std::vector<Eigen::Vector3d> line;
  std::vector<Eigen::Vector3d> same;
  for (int k = 0; k < 50; ++k) {
    line.emplace_back(k * 1.0, 2.0 * k, -0.5 * k);
    same.emplace_back(1.0, 2.0, 3.0);
  }
  try {
    AlignPoints(line, line, AlignmentType::kSe3, "flight.tum");
    FAIL() << "collinear points must be rejected";
  } catch (const InputError& error) {
    EXPECT_NE(std::string(error.what()).find("collinear"), std::string::npos) << error.what();
    EXPECT_NE(std::string(error.what()).find("flight.tum"), std::string::npos);
  }
  EXPECT_THROW(AlignPoints(same, same, AlignmentType::kSim3, "test"), InputError);
  std::vector<Eigen::Vector3d> with_nan = line;
  with_nan[5].x() = std::nan("");
  EXPECT_THROW(AlignPoints(with_nan, line, AlignmentType::kNone, "test"), InputError);
  EXPECT_THROW(AlignPoints(line, two, AlignmentType::kSe3, "test"), InputError);
  // "none" needs no spread.
  const PointAlignment none = AlignPoints(line, line, AlignmentType::kNone, "test");
  EXPECT_EQ(none.target_from_source.scale, 1.0);
  EXPECT_LT(none.rms_residual_m, 1e-12);
}

TEST(AlignmentTest, Sim3InverseAndPoseTransform) {
  Sim3d s;
  s.scale = 2.0;
  s.rotation = Eigen::Quaterniond(Eigen::AngleAxisd(0.3, Eigen::Vector3d(1, 2, 3).normalized()));
  s.translation = Eigen::Vector3d(1, -2, 0.5);
  const Eigen::Vector3d p(0.7, 0.1, -4.0);
  EXPECT_LT((s.Inverse() * (s * p) - p).norm(), 1e-12);
  const Rigid3d pose(Eigen::Quaterniond(Eigen::AngleAxisd(1.0, Eigen::Vector3d::UnitZ())), p);
  const Rigid3d mapped = s.TransformPose(pose);
  EXPECT_LT((mapped.translation - s * p).norm(), 1e-12);
  EXPECT_LT(RotationAngleBetween(mapped.rotation, s.rotation * pose.rotation), 1e-12);
  EXPECT_LT((s.ToMatrix().topRightCorner<3, 1>() - s.translation).norm(), 1e-15);
}

}  // namespace
}  // namespace pavemap

namespace pavemap {
namespace {

// A straight, level flight with GPS noise: plain SE(3) Umeyama leaves the roll about the
// track to the noise, the known-up fit recovers the transform.
TEST(AlignmentTest, KnownUpFixesTheRollOfAStraightFlight) {
  std::mt19937 rng(17);
  std::normal_distribution<double> noise(0.0, 1.0);
  const Eigen::Quaterniond enu_from_world_rotation =
      Eigen::AngleAxisd(0.7, Eigen::Vector3d::UnitZ()) *
      Eigen::AngleAxisd(0.2, Eigen::Vector3d(1, 1, 0).normalized()) *
      Eigen::Quaterniond(Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitX()));
  const Eigen::Vector3d enu_from_world_translation(5.0, -7.0, 20.0);
  std::vector<Eigen::Vector3d> in_world;
  std::vector<Eigen::Vector3d> gps;
  for (int k = 0; k < 600; ++k) {
    const Eigen::Vector3d truth_enu(0.6 * k, 0.3 * k, 0.0);  // a straight line
    in_world.push_back(enu_from_world_rotation.conjugate() *
                       (truth_enu - enu_from_world_translation));
    gps.push_back(truth_enu + Eigen::Vector3d(noise(rng), noise(rng), 1.5 * noise(rng)));
  }
  const Eigen::Vector3d up_in_world = enu_from_world_rotation.conjugate() * Eigen::Vector3d::UnitZ();
  const PointAlignment fit = AlignPointsWithKnownUp(in_world, gps, up_in_world, "test");
  const Sim3d& s = fit.target_from_source;
  // Up maps to up exactly; the heading error is ~σ/(√N·spread) ≈ 1e-3 rad at most.
  EXPECT_LT((s.rotation * up_in_world - Eigen::Vector3d::UnitZ()).norm(), 1e-12);
  EXPECT_LT(RotationAngleBetween(s.rotation, enu_from_world_rotation), 2e-3);
  EXPECT_LT((s * in_world[300] - (enu_from_world_rotation * in_world[300] +
                                  enu_from_world_translation)).norm(), 0.3);
  // Without noise it is exact.
  std::vector<Eigen::Vector3d> exact;
  for (const Eigen::Vector3d& p : in_world) {
    exact.push_back(enu_from_world_rotation * p + enu_from_world_translation);
  }
  const PointAlignment exact_fit = AlignPointsWithKnownUp(in_world, exact, up_in_world, "test");
  EXPECT_LT(RotationAngleBetween(exact_fit.target_from_source.rotation, enu_from_world_rotation),
            1e-9);
  EXPECT_LT(exact_fit.rms_residual_m, 1e-9);
  // A hovering drone has no heading to fit.
  const std::vector<Eigen::Vector3d> hover(10, Eigen::Vector3d(1, 2, 3));
  EXPECT_THROW(AlignPointsWithKnownUp(hover, hover, up_in_world, "test"), InputError);
  EXPECT_THROW(AlignPointsWithKnownUp(in_world, exact, Eigen::Vector3d::Zero(), "test"),
               InputError);
}

}  // namespace
}  // namespace pavemap
