#include "eval/trajectory_metrics.h"

#include <gtest/gtest.h>

#include "core/error.h"
#include "synthetic_trajectories.h"

namespace pavemap {
namespace {

ReferenceTrajectory PosesReference(const std::vector<StampedPose>& poses) {
  ReferenceTrajectory r;
  r.poses = poses;
  r.has_orientation = true;
  r.is_enu = true;
  r.source = "truth";
  return r;
}

TEST(TrajectoryMetricsTest, AteOfAConstantOffsetWithoutAlignment) {
  const std::vector<StampedPose> truth = testing::MakeFlight(30.0, 10.0);
  const std::vector<StampedPose> estimate = testing::TransformTrajectory(
      truth, 1.0, Eigen::Quaterniond::Identity(), Eigen::Vector3d(0.3, 0.4, 1.2));
  EvalOptions options;
  options.alignment = AlignmentType::kNone;
  const EstimateEvaluation e =
      EvaluateEstimate(estimate, "est", "est", PosesReference(truth), options);
  EXPECT_EQ(e.num_used, static_cast<int>(truth.size()));
  EXPECT_NEAR(e.ate_horizontal.mean, 0.5, 1e-12);
  EXPECT_NEAR(e.ate_horizontal.sd, 0.0, 1e-9);
  EXPECT_NEAR(e.ate_vertical.median, 1.2, 1e-12);
  EXPECT_NEAR(e.ate_3d.rmse, 1.3, 1e-12);
  EXPECT_LT(e.rde_stats.max, 1e-9);  // a shift keeps every distance
  // SE(3) alignment removes the offset entirely.
  options.alignment = AlignmentType::kSe3;
  const EstimateEvaluation aligned =
      EvaluateEstimate(estimate, "est", "est", PosesReference(truth), options);
  EXPECT_LT(aligned.ate_3d.max, 1e-9);
}

TEST(TrajectoryMetricsTest, RdeOfAScaledTrajectoryIsTheScaledDistance) {
  // Positions scaled by 1.01 about the origin: every horizontal distance grows by 1 %, so
  // RDE_i = 0.01 · |Π(g_{i+Δ} − g_i)| exactly (no alignment).
  const std::vector<StampedPose> truth = testing::MakeFlight(30.0, 10.0);
  const std::vector<StampedPose> estimate =
      testing::TransformTrajectory(truth, 1.01, Eigen::Quaterniond::Identity(),
                                   Eigen::Vector3d::Zero());
  EvalOptions options;
  options.alignment = AlignmentType::kNone;
  options.rde_delta = 20;
  const EstimateEvaluation e =
      EvaluateEstimate(estimate, "est", "est", PosesReference(truth), options);
  ASSERT_EQ(e.rde.size(), truth.size() - 20);
  for (const RdePair& p : e.rde) {
    EXPECT_EQ(p.j, p.i + 20);
    EXPECT_NEAR(p.error_m, 0.01 * p.reference_distance_m, 1e-9);
  }
}

TEST(TrajectoryMetricsTest, RdePairsInMetresAndSecondsAndNeverAcrossSegments) {
  std::vector<Eigen::Vector3d> line;
  std::vector<double> times;
  std::vector<int> segments;
  for (int k = 0; k < 10; ++k) {
    line.emplace_back(k * 1.0, 0.0, 0.0);
    times.push_back(0.1 * k);  // inexact in binary, on purpose
    segments.push_back(k < 6 ? 0 : 1);
  }
  const auto metres = SelectRdePairs(line, times, segments, 2.5, DeltaUnit::kMeters);
  const std::vector<std::pair<int, int>> expected_metres = {{0, 3}, {1, 4}, {2, 5}, {6, 9}};
  EXPECT_EQ(metres, expected_metres);
  const auto seconds = SelectRdePairs(line, times, segments, 0.3, DeltaUnit::kSeconds);
  EXPECT_EQ(seconds, expected_metres);  // 0.3 s = 3 samples, despite 0.1·k rounding
  const auto samples = SelectRdePairs(line, times, segments, 2, DeltaUnit::kSamples);
  const std::vector<std::pair<int, int>> expected_samples = {
      {0, 2}, {1, 3}, {2, 4}, {3, 5}, {6, 8}, {7, 9}};
  EXPECT_EQ(samples, expected_samples);
}

TEST(TrajectoryMetricsTest, RpePairsFollowEvosConsecutiveRule) {
  std::vector<Eigen::Vector3d> line;
  std::vector<double> times;
  for (int k = 0; k < 11; ++k) {
    line.emplace_back(k * 1.0, 0.0, 0.0);
    times.push_back(k * 1.0);
  }
  const std::vector<int> one_segment(11, 0);
  // evo filter_pairs_by_path: indices where the path since the last index first reaches Δ
  // (starting from pose 0): 3, 6, 9 → pairs (3, 6), (6, 9).
  const std::vector<std::pair<int, int>> expected = {{3, 6}, {6, 9}};
  EXPECT_EQ(SelectRpePairs(line, times, one_segment, 2.5, DeltaUnit::kMeters), expected);
  // evo filter_pairs_by_index: 0, Δ, 2Δ … → (0, 4), (4, 8).
  const std::vector<std::pair<int, int>> by_index = {{0, 4}, {4, 8}};
  EXPECT_EQ(SelectRpePairs(line, times, one_segment, 4, DeltaUnit::kSamples), by_index);
  EXPECT_EQ(SelectRpePairs(line, times, one_segment, 2.5, DeltaUnit::kSeconds), expected);
}

TEST(TrajectoryMetricsTest, RpeOfKnownRelativeErrors) {
  // (1) A world-frame turn growing by 1° a sample: P_k = (Rz(k°)·R_k, t_k). The RPE rotation
  // E = Q_rel⁻¹ P_rel is then R_j⁻¹ Rz(Δ°) R_j: exactly Δ° for every pair.
  const std::vector<StampedPose> truth = testing::MakeFlight(20.0, 10.0);
  std::vector<StampedPose> turned = truth;
  for (size_t k = 0; k < turned.size(); ++k) {
    const Eigen::Quaterniond extra(
        Eigen::AngleAxisd(k * M_PI / 180.0, Eigen::Vector3d::UnitZ()));
    turned[k].pose = Rigid3d(extra * turned[k].pose.rotation, turned[k].pose.translation);
  }
  EvalOptions options;
  options.alignment = AlignmentType::kNone;
  options.rpe_delta = 10;
  options.rpe_delta_unit = DeltaUnit::kSamples;
  const EstimateEvaluation e =
      EvaluateEstimate(turned, "est", "est", PosesReference(truth), options);
  ASSERT_TRUE(e.has_rpe);
  ASSERT_EQ(e.rpe.size(), 20u);  // 201 samples: ids 0, 10, …, 200
  EXPECT_NEAR(e.rpe_rotation_deg.mean, 10.0, 1e-9);
  EXPECT_NEAR(e.rpe_rotation_deg.sd, 0.0, 1e-9);
  // (2) Positions scaled by 1.01, rotations exact: |t(E)| = 0.01·|t_j − t_i|, no rotation.
  const std::vector<StampedPose> scaled = testing::TransformTrajectory(
      truth, 1.01, Eigen::Quaterniond::Identity(), Eigen::Vector3d::Zero());
  const EstimateEvaluation s =
      EvaluateEstimate(scaled, "est", "est", PosesReference(truth), options);
  ASSERT_EQ(s.rpe.size(), 20u);
  for (const RpePair& pair : s.rpe) {
    const double distance =
        (truth[pair.j].pose.translation - truth[pair.i].pose.translation).norm();
    EXPECT_NEAR(pair.translation_m, 0.01 * distance, 1e-9);
    EXPECT_LT(pair.rotation_deg, 1e-6);
  }
}

TEST(TrajectoryMetricsTest, LeverArmIsAppliedBeforeComparison) {
  // The GPS antenna sits 0.2 m ahead and 0.5 m above the camera: the reference is the antenna.
  const std::vector<StampedPose> truth = testing::MakeFlight(30.0, 10.0);
  const Eigen::Vector3d antenna_in_cam(0.0, -0.5, 0.2);
  ReferenceTrajectory gps;
  for (const StampedPose& p : truth) {
    gps.poses.push_back({p.timestamp_s, Rigid3d(Eigen::Quaterniond::Identity(),
                                                p.pose * antenna_in_cam)});
  }
  gps.is_enu = true;
  gps.source = "gps";
  EvalOptions options;
  options.alignment = AlignmentType::kNone;
  EXPECT_NEAR(EvaluateEstimate(truth, "est", "est", gps, options).ate_3d.mean,
              antenna_in_cam.norm(), 1e-9);
  options.lever_arm_m = antenna_in_cam;
  EXPECT_LT(EvaluateEstimate(truth, "est", "est", gps, options).ate_3d.max, 1e-9);
}

TEST(TrajectoryMetricsTest, AlignFirstSecondsUsesOnlyTheStart) {
  // The estimate is exact for 20 s, then drifts: aligning on the first 20 s leaves those
  // samples error-free and shows the drift; aligning on all spreads it out.
  const std::vector<StampedPose> truth = testing::MakeFlight(60.0, 10.0);
  std::vector<StampedPose> estimate = truth;
  for (StampedPose& p : estimate) {
    const double t = p.timestamp_s - truth.front().timestamp_s;
    if (t > 20.0) p.pose.translation += Eigen::Vector3d(0.0, 0.05 * (t - 20.0), 0.02 * (t - 20.0));
  }
  EvalOptions options;
  options.align_first_s = 20.0;
  const EstimateEvaluation e =
      EvaluateEstimate(estimate, "est", "est", PosesReference(truth), options);
  EXPECT_EQ(e.fit.num_points, 201);
  for (size_t k = 0; k <= 200; ++k) EXPECT_LT(e.ate_3d_m[k], 1e-9);
  EXPECT_NEAR(e.ate_3d.max, std::hypot(0.05, 0.02) * 40.0, 1e-6);
  options.align_first_s = 0.0;
  EXPECT_LT(EvaluateEstimate(estimate, "est", "est", PosesReference(truth), options).ate_3d.max,
            e.ate_3d.max);
}

TEST(TrajectoryMetricsTest, OptionsAreChecked) {
  EvalOptions options;
  options.max_gap_s = 0.0;
  EXPECT_THROW(options.Check(), std::invalid_argument);
  options = EvalOptions();
  options.rde_delta = 2.5;  // samples must be whole
  EXPECT_THROW(options.Check(), std::invalid_argument);
  options = EvalOptions();
  options.enu_origin = {1.0, 2.0};
  EXPECT_THROW(options.Check(), std::invalid_argument);
}

}  // namespace
}  // namespace pavemap
