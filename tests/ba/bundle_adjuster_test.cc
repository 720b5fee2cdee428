#include "ba/bundle_adjuster.h"

#include <ceres/problem.h>
#include <ceres/solver.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cstring>
#include <nlohmann/json.hpp>
#include <random>
#include <set>

#include "ba/cost_functions.h"
#include "ba/pose_parameterization.h"
#include "core/error.h"
#include "synthetic_ba_world.h"

namespace pavemap {
namespace {

using testing::CenterError;
using testing::MakeSyntheticBaWorld;
using testing::SyntheticBaWorld;
using testing::SyntheticBaWorldOptions;
using testing::TiltErrorRad;

constexpr double kDeg = M_PI / 180.0;

struct PoseErrors {
  double max_rotation_rad = 0.0;
  double max_center_m = 0.0;
  double mean_tilt_rad = 0.0;
  double max_tilt_rad = 0.0;
};

PoseErrors ErrorsOf(const SparseMap& estimate, const SyntheticBaWorld& world, bool keyframes) {
  PoseErrors errors;
  int count = 0;
  for (size_t i = 0; i < estimate.frames.size(); ++i) {
    if (estimate.frames[i].is_keyframe != keyframes) continue;
    const Rigid3d& a = estimate.frames[i].cam_from_world;
    const Rigid3d& b = world.truth.frames[i].cam_from_world;
    errors.max_rotation_rad =
        std::max(errors.max_rotation_rad, RotationAngleBetween(a.rotation, b.rotation));
    errors.max_center_m = std::max(errors.max_center_m, CenterError(a, b));
    const double tilt = TiltErrorRad(a, b, world.normal_in_world);
    errors.mean_tilt_rad += tilt;
    errors.max_tilt_rad = std::max(errors.max_tilt_rad, tilt);
    ++count;
  }
  if (count > 0) errors.mean_tilt_rad /= count;
  return errors;
}

// Landmarks seen by at least two keyframes: the ones the BA optimises.
std::vector<char> MultiKeyframeLandmarks(const SparseMap& map) {
  std::vector<std::set<int>> keyframes(map.landmarks.size());
  for (const StereoObservation& observation : map.observations) {
    if (map.frames[observation.frame_id].is_keyframe) {
      keyframes[observation.landmark_id].insert(observation.frame_id);
    }
  }
  std::vector<char> multi(map.landmarks.size(), 0);
  for (size_t i = 0; i < multi.size(); ++i) multi[i] = keyframes[i].size() >= 2;
  return multi;
}

struct RelativeErrors {
  double max_translation_m = 0.0;
  double max_rotation_rad = 0.0;
};

// Errors of each non-keyframe's pose relative to the keyframe before it.
RelativeErrors RelativeToPreviousKeyframe(const SparseMap& estimate, const SyntheticBaWorld& world) {
  RelativeErrors errors;
  int keyframe = -1;
  for (size_t i = 0; i < estimate.frames.size(); ++i) {
    if (estimate.frames[i].is_keyframe) {
      keyframe = static_cast<int>(i);
      continue;
    }
    if (keyframe < 0) continue;
    const Rigid3d estimated = estimate.frames[i].cam_from_world *
                              estimate.frames[keyframe].cam_from_world.Inverse();
    const Rigid3d truth = world.truth.frames[i].cam_from_world *
                          world.truth.frames[keyframe].cam_from_world.Inverse();
    errors.max_translation_m =
        std::max(errors.max_translation_m, (estimated.translation - truth.translation).norm());
    errors.max_rotation_rad =
        std::max(errors.max_rotation_rad, RotationAngleBetween(estimated.rotation, truth.rotation));
  }
  return errors;
}

double MaxPointError(const SparseMap& estimate, const SparseMap& truth) {
  const std::vector<char> optimised = MultiKeyframeLandmarks(truth);
  double error = 0.0;
  for (size_t i = 0; i < estimate.landmarks.size(); ++i) {
    if (!estimate.landmarks[i].valid || !optimised[i]) continue;
    error = std::max(error,
                     (estimate.landmarks[i].point_in_world - truth.landmarks[i].point_in_world).norm());
  }
  return error;
}

TEST(BundleAdjuster, NoiseFreeWorldIsRecoveredExactly) {
  SyntheticBaWorldOptions world_options;
  world_options.pixel_noise = 0.0;
  world_options.normal_noise_deg = 0.0;
  world_options.roughness_m = 0.0;
  SyntheticBaWorld world = MakeSyntheticBaWorld(world_options);
  const PoseErrors before = ErrorsOf(world.map, world, true);
  ASSERT_GT(before.max_rotation_rad, 0.2 * kDeg);
  ASSERT_GT(before.max_center_m, 0.02);

  BaOptions options;
  options.function_tolerance = 1e-12;
  options.parameter_tolerance = 1e-12;
  BundleAdjuster adjuster(options);
  const BaSummary summary = adjuster.Solve(BaProblemConfig::AllKeyframes(world.map), &world.map);
  EXPECT_TRUE(summary.IsSolutionUsable());
  EXPECT_EQ(summary.num_keyframes, world_options.num_keyframes);
  EXPECT_EQ(summary.num_constant_keyframes, 1);
  EXPECT_EQ(summary.num_normal_residuals, world_options.num_keyframes);
  EXPECT_EQ(summary.num_outliers_removed, 0);
  EXPECT_GT(summary.num_stereo_residuals, 1000);
  EXPECT_LT(summary.final_cost, 1e-12 * summary.initial_cost + 1e-12);

  const PoseErrors after = ErrorsOf(world.map, world, true);
  EXPECT_LT(after.max_rotation_rad, 1e-7);
  EXPECT_LT(after.max_center_m, 1e-7);
  EXPECT_LT(MaxPointError(world.map, world.truth), 1e-6);
}

TEST(BundleAdjuster, NoisyWorldIsRecoveredWithinTolerances) {
  for (const double lambda : {0.0, BaOptions{}.normal_weight}) {
    SyntheticBaWorld world = MakeSyntheticBaWorld(SyntheticBaWorldOptions{});
    BaOptions options;
    options.normal_weight = lambda;
    const BaSummary summary =
        BundleAdjuster(options).Solve(BaProblemConfig::AllKeyframes(world.map), &world.map);
    EXPECT_TRUE(summary.IsSolutionUsable());
    EXPECT_EQ(summary.num_normal_residuals, lambda > 0 ? 20 : 0);
    const PoseErrors after = ErrorsOf(world.map, world, true);
    // Perturbations were 0.5° and 3 cm; 0.5-px noise leaves sub-0.1°, few-mm errors.
    EXPECT_LT(after.max_rotation_rad, 0.1 * kDeg) << "lambda " << lambda;
    EXPECT_LT(after.max_center_m, 0.01) << "lambda " << lambda;
    // With Gaussian 0.5-px noise, almost no observation fails the 95 % test... but ~5 % do.
    EXPECT_LT(summary.num_outliers_removed, 0.08 * summary.num_stereo_residuals);
  }
}

TEST(BundleAdjuster, NormalFactorAloneRestoresRollAndPitch) {
  // One keyframe, no landmarks: only its normal residual (n_w constant) acts on it.
  SyntheticBaWorld world = MakeSyntheticBaWorld(SyntheticBaWorldOptions{});
  const Rigid3d truth = world.truth.frames[5].cam_from_world;
  Rigid3d pose = truth;
  // 3° of roll and pitch about the camera's x and y axes, 2° of yaw about the normal.
  const Eigen::Vector3d up_in_cam = truth.rotation * world.normal_in_world;
  pose.rotation = Eigen::AngleAxisd(2.0 * kDeg, up_in_cam) *
                  Eigen::AngleAxisd(3.0 * kDeg, Eigen::Vector3d::UnitX()) *
                  Eigen::AngleAxisd(3.0 * kDeg, Eigen::Vector3d::UnitY()) * pose.rotation;
  ASSERT_GT(TiltErrorRad(pose, truth, world.normal_in_world), 4.0 * kDeg);

  ceres::Problem problem;
  AddPoseParameterBlocks(&problem, &pose);
  problem.AddResidualBlock(
      GroundNormalFixedWorldCost::Create(world.truth.frames[5].ground.normal_in_cam,
                                         world.normal_in_world),
      nullptr, Rotation(&pose));
  problem.SetParameterBlockConstant(Translation(&pose));
  ceres::Solver::Options options;
  ceres::Solver::Summary summary;
  ceres::Solve(options, &problem, &summary);
  // Roll/pitch back to the measured normal's accuracy (0.2° noise); yaw stays where it was.
  EXPECT_LT(TiltErrorRad(pose, truth, world.normal_in_world), 0.3 * kDeg);
  EXPECT_GT(RotationAngleBetween(pose.rotation, truth.rotation), 1.5 * kDeg);
}

TEST(BundleAdjuster, NormalFactorRestoresTiltOfKeyframeThatReprojectionCannot) {
  // A keyframe left with at most six monocular observations within 60 px of the image
  // centre: a narrow field of view over a plane, where pitch/roll trade against translation,
  // so reprojection alone cannot restore a 2°+2° tilt error. Its normal residual can, to the
  // accuracy of the measured normal (0.2° noise). Three worlds, so no seed is special.
  for (const unsigned seed : {3u, 4u, 5u}) {
    SyntheticBaWorldOptions world_options;
    world_options.seed = seed;
    double tilt_error[2];
    for (int with_normal = 0; with_normal < 2; ++with_normal) {
      SyntheticBaWorld world = MakeSyntheticBaWorld(world_options);
      const int target = 10;
      int kept = 0;
      std::vector<StereoObservation> observations;
      for (StereoObservation observation : world.map.observations) {
        if (observation.frame_id == target) {
          const double radius = std::hypot(observation.measurement.x() - world.map.rig.cx,
                                           observation.measurement.y() - world.map.rig.cy);
          if (radius > 60.0 || kept >= 6) continue;
          ++kept;
          observation.has_right = false;
        }
        observations.push_back(observation);
      }
      ASSERT_GE(kept, 2);
      world.map.observations = observations;
      Rigid3d& pose = world.map.frames[target].cam_from_world;
      pose.rotation = Eigen::AngleAxisd(2.0 * kDeg, Eigen::Vector3d::UnitX()) *
                      Eigen::AngleAxisd(-2.0 * kDeg, Eigen::Vector3d::UnitY()) * pose.rotation;
      BaOptions options;
      options.normal_weight = with_normal ? BaOptions{}.normal_weight : 0.0;
      BundleAdjuster(options).Solve(BaProblemConfig::AllKeyframes(world.map), &world.map);
      tilt_error[with_normal] = TiltErrorRad(world.map.frames[target].cam_from_world,
                                             world.truth.frames[target].cam_from_world,
                                             world.normal_in_world);
    }
    EXPECT_GT(tilt_error[0], 1.0 * kDeg) << "seed " << seed;  // reprojection alone
    EXPECT_LT(tilt_error[1], 0.4 * kDeg) << "seed " << seed;  // with the normal factor
  }
}

TEST(BundleAdjuster, SolvesOnTheFixedSizeSchurKernels) {
  // Stereo and monocular observations and the normal factor with n_w free: every landmark row
  // three residuals tall and n_w kept out of the eliminated set, so Ceres runs its 3,3,3
  // kernels (a 2-row mono residual or an eliminated n_w gives a "d" here and twice the
  // linear-solver time).
  SyntheticBaWorld world = MakeSyntheticBaWorld(SyntheticBaWorldOptions{});
  int mono = 0;
  for (size_t i = 0; i < world.map.observations.size(); i += 5, ++mono) {
    world.map.observations[i].has_right = false;
  }
  ASSERT_GT(mono, 10);
  // A few gross outliers, so that the second solve (after the χ² rejection) runs too.
  for (size_t i = 1; i < world.map.observations.size(); i += 97) {
    world.map.observations[i].measurement.x() += 25.0;
  }
  BaOptions options;
  options.normal_weight = BaOptions{}.normal_weight;
  ASSERT_GT(options.normal_weight, 0.0);
  const BaSummary summary =
      BundleAdjuster(options).Solve(BaProblemConfig::AllKeyframes(world.map), &world.map);
  ASSERT_GT(summary.num_mono_residuals, 0);
  ASSERT_GT(summary.num_normal_residuals, 0);
  ASSERT_GT(summary.num_outliers_removed, 0);
  EXPECT_EQ(summary.first_solve.schur_structure, "3,3,3");
  EXPECT_EQ(summary.second_solve.schur_structure, "3,3,3");
}

TEST(BundleAdjuster, NormalInWorldRecoversKnownGroundTilt) {
  SyntheticBaWorldOptions world_options;
  world_options.ground_tilt_deg = 5.0;
  SyntheticBaWorld world = MakeSyntheticBaWorld(world_options);
  // Start from a level estimate of n_w, 5° off.
  world.map.normal_in_world = Eigen::Vector3d(0, 0, 1);
  const BaSummary summary =
      BundleAdjuster(BaOptions{}).Solve(BaProblemConfig::AllKeyframes(world.map), &world.map);
  const double error = std::acos(std::clamp(world.map.normal_in_world.dot(world.normal_in_world), -1.0, 1.0));
  EXPECT_LT(error, 0.1 * kDeg);
  EXPECT_NEAR(summary.normal_in_world_change_deg, 5.0, 0.1);
  EXPECT_NEAR(world.map.normal_in_world.norm(), 1.0, 1e-12);

  // Held constant, it does not move.
  SyntheticBaWorld fixed = MakeSyntheticBaWorld(world_options);
  fixed.map.normal_in_world = Eigen::Vector3d(0, 0, 1);
  BaProblemConfig config = BaProblemConfig::AllKeyframes(fixed.map);
  config.SetNormalInWorldFree(false);
  BundleAdjuster(BaOptions{}).Solve(config, &fixed.map);
  EXPECT_NEAR((fixed.map.normal_in_world - Eigen::Vector3d(0, 0, 1)).norm(), 0.0, 1e-12);
}

TEST(BundleAdjuster, AutomaticNormalWeightFollowsTheNormalsAgreement) {
  // Exact normals on a planar world: λ goes to its cap (n_k trusted to 0.02°). λ is taken
  // from the input poses (the VO's), so they are exact here.
  SyntheticBaWorldOptions world_options;
  world_options.num_keyframes = 40;
  world_options.translation_noise_m = 0.0;
  world_options.rotation_noise_deg = 0.0;
  SyntheticBaWorld planar = MakeSyntheticBaWorld(world_options);
  BaOptions options;
  ASSERT_EQ(options.normal_weight_mode, NormalWeightMode::kAuto);
  const BaSummary flat = BundleAdjuster(options).Solve(BaProblemConfig::AllKeyframes(planar.map), &planar.map);
  EXPECT_GT(flat.normal_weight_used, 1e5);  // the world's n_k noise is ~0.1°
  EXPECT_LE(flat.normal_weight_used, kMaxNormalWeight);
  // A road whose normal bends by up to 1° along the flight (a vertical curve), measured
  // exactly: the residuals against one n_w are correlated, so λ drops by orders of
  // magnitude instead of forcing every keyframe's attitude onto the mean normal.
  SyntheticBaWorld curved = MakeSyntheticBaWorld(world_options);
  testing::BendRoadNormals(1.0, &curved.map);
  const int n = static_cast<int>(curved.map.frames.size());
  const BaSummary bent = BundleAdjuster(options).Solve(BaProblemConfig::AllKeyframes(curved.map), &curved.map);
  EXPECT_GT(bent.normal_tau, 5.0);
  EXPECT_LT(bent.normal_weight_used, 0.01 * flat.normal_weight_used);
  // The attitudes are not forced onto the mean normal (that would tilt the end keyframes by
  // up to 1°).
  EXPECT_LT(ErrorsOf(curved.map, curved, true).max_rotation_rad, 0.3 * kDeg);
  options.normal_weight_mode = NormalWeightMode::kFixed;
  SyntheticBaWorld fixed = MakeSyntheticBaWorld(world_options);
  for (int i = 0; i < n; ++i) fixed.map.frames[i].ground = curved.map.frames[i].ground;
  const BaSummary fixed_summary =
      BundleAdjuster(options).Solve(BaProblemConfig::AllKeyframes(fixed.map), &fixed.map);
  EXPECT_EQ(fixed_summary.normal_weight_used, options.normal_weight);
}

TEST(BundleAdjuster, TenPercentOutliersAreRejectedWithoutBias) {
  SyntheticBaWorld clean = MakeSyntheticBaWorld(SyntheticBaWorldOptions{});
  SyntheticBaWorld dirty = MakeSyntheticBaWorld(SyntheticBaWorldOptions{});
  std::mt19937 rng(99);
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  std::vector<char> corrupted(dirty.map.observations.size(), 0);
  int num_corrupted = 0;
  // Observations of landmarks seen by one keyframe only are not in the BA (nothing to test
  // them against); corrupt the others.
  const std::vector<char> optimised = MultiKeyframeLandmarks(dirty.map);
  for (size_t i = 0; i < dirty.map.observations.size(); ++i) {
    if (uniform(rng) >= 0.10 || !optimised[dirty.map.observations[i].landmark_id]) continue;
    // A wrong match: 8–40 px away in a random direction, the same disparity error in u_r.
    const double angle = 2 * M_PI * uniform(rng);
    const double radius = 8.0 + 32.0 * uniform(rng);
    const Eigen::Vector3d offset(radius * std::cos(angle), radius * std::sin(angle),
                                 radius * std::cos(angle) + 4.0 * (uniform(rng) - 0.5));
    dirty.map.observations[i].measurement += offset;
    corrupted[i] = 1;
    ++num_corrupted;
  }
  // The BA keeps the order of the observations it does not remove: match by content.
  const std::vector<StereoObservation> before = dirty.map.observations;

  const BaSummary clean_summary =
      BundleAdjuster(BaOptions{}).Solve(BaProblemConfig::AllKeyframes(clean.map), &clean.map);
  const BaSummary summary =
      BundleAdjuster(BaOptions{}).Solve(BaProblemConfig::AllKeyframes(dirty.map), &dirty.map);

  // Which corrupted observations are still in the map?
  int corrupted_kept = 0;
  size_t j = 0;
  int clean_removed = 0;
  for (size_t i = 0; i < before.size(); ++i) {
    const bool kept = j < dirty.map.observations.size() &&
                      dirty.map.observations[j].frame_id == before[i].frame_id &&
                      dirty.map.observations[j].landmark_id == before[i].landmark_id &&
                      dirty.map.observations[j].measurement == before[i].measurement;
    if (kept) ++j;
    if (corrupted[i] && kept) ++corrupted_kept;
    if (!corrupted[i] && !kept) ++clean_removed;
  }
  EXPECT_EQ(j, dirty.map.observations.size());
  EXPECT_EQ(summary.num_outliers_removed + summary.num_frame_outliers_removed,
            static_cast<int>(before.size() - dirty.map.observations.size()));
  // A few corrupted observations survive when their landmark, seen by two or three
  // keyframes with a 7-px disparity, moved in depth to absorb them (their χ² then passes).
  EXPECT_LT(corrupted_kept, 0.03 * num_corrupted);
  // Gaussian inliers beyond the 95 % bound are also rejected: a few percent, not more.
  EXPECT_LT(clean_removed, 0.07 * (before.size() - num_corrupted));

  // No bias: the result is about as accurate as the outlier-free solve (the rejections also
  // cost some good observations, so not exactly as accurate).
  const PoseErrors clean_errors = ErrorsOf(clean.map, clean, true);
  const PoseErrors errors = ErrorsOf(dirty.map, dirty, true);
  EXPECT_LT(errors.max_rotation_rad, 1.6 * clean_errors.max_rotation_rad);
  EXPECT_LT(errors.max_center_m, 1.6 * clean_errors.max_center_m);
  EXPECT_LT(errors.max_center_m, 0.012);
  // Without the χ² rejection the same outliers do bias it.
  SyntheticBaWorld unrejected = dirty;
  unrejected.map = MakeSyntheticBaWorld(SyntheticBaWorldOptions{}).map;
  unrejected.map.observations = before;
  BaOptions no_rejection;
  no_rejection.reject_outliers = false;
  no_rejection.reprojection_loss = BaLoss::kTrivial;
  BundleAdjuster(no_rejection).Solve(BaProblemConfig::AllKeyframes(unrejected.map), &unrejected.map);
  EXPECT_GT(ErrorsOf(unrejected.map, dirty, true).max_center_m, 2.0 * errors.max_center_m);
  (void)clean_summary;
}

// RMS camera-centre error of the keyframes (m).
double KeyframeCenterRms(const SparseMap& estimate, const SyntheticBaWorld& world) {
  double sum = 0.0;
  int count = 0;
  for (size_t i = 0; i < estimate.frames.size(); ++i) {
    if (!estimate.frames[i].is_keyframe) continue;
    const double error =
        CenterError(estimate.frames[i].cam_from_world, world.truth.frames[i].cam_from_world);
    sum += error * error;
    ++count;
  }
  return std::sqrt(sum / count);
}

// The σ measured after the first solve is the observations' own: 0.5 px and 0.1 px (both
// whitened by the pyramid level).
TEST(BundleAdjuster, MeasuredPixelSigmaIsTheObservationNoise) {
  for (const double pixel_noise : {0.5, 0.1}) {
    SyntheticBaWorldOptions world_options;
    world_options.pixel_noise = pixel_noise;
    SyntheticBaWorld world = MakeSyntheticBaWorld(world_options);
    const BaOptions options;
    const BaSummary summary =
        BundleAdjuster(options).Solve(BaProblemConfig::AllKeyframes(world.map), &world.map);
    EXPECT_NEAR(summary.pixel_sigma_measured, pixel_noise, 0.1 * pixel_noise) << pixel_noise;
    // The unit is 2 σ, but never looser than the configured 1 px.
    EXPECT_DOUBLE_EQ(summary.pixel_sigma_used,
                     std::min(options.pixel_sigma,
                              options.measured_sigma_factor * summary.pixel_sigma_measured));
  }
  // Not measured: the configured unit.
  SyntheticBaWorld world = MakeSyntheticBaWorld(SyntheticBaWorldOptions{});
  BaOptions fixed;
  fixed.measure_pixel_sigma = false;
  fixed.pixel_sigma = 0.7;
  const BaSummary summary =
      BundleAdjuster(fixed).Solve(BaProblemConfig::AllKeyframes(world.map), &world.map);
  EXPECT_EQ(summary.pixel_sigma_measured, 0.0);
  EXPECT_EQ(summary.pixel_sigma_used, 0.7);
}

// Observations good to 0.1 px with 10 % of them 1.5–4 px off (a feature that slid along an
// edge): a 1-px unit's χ² bound (2.8 px) keeps many of those, the measured σ's (2 × ~0.15 px)
// rejects them, and the poses are better for it.
TEST(BundleAdjuster, MeasuredPixelSigmaRejectsOutliersThatAOnePixelUnitKeeps) {
  SyntheticBaWorldOptions world_options;
  world_options.pixel_noise = 0.1;
  SyntheticBaWorld world = MakeSyntheticBaWorld(world_options);
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  const std::vector<char> optimised = MultiKeyframeLandmarks(world.map);
  for (StereoObservation& observation : world.map.observations) {
    if (uniform(rng) >= 0.10 || !optimised[observation.landmark_id]) continue;
    const double angle = 2 * M_PI * uniform(rng);
    const double radius = 1.5 + 2.5 * uniform(rng);
    observation.measurement += Eigen::Vector3d(radius * std::cos(angle), radius * std::sin(angle),
                                               radius * std::cos(angle));
  }
  SyntheticBaWorld measured = world;
  const BaSummary measured_summary =
      BundleAdjuster(BaOptions{}).Solve(BaProblemConfig::AllKeyframes(measured.map), &measured.map);
  SyntheticBaWorld one_pixel = world;
  BaOptions one_pixel_options;
  one_pixel_options.measure_pixel_sigma = false;
  const BaSummary one_pixel_summary = BundleAdjuster(one_pixel_options)
                                          .Solve(BaProblemConfig::AllKeyframes(one_pixel.map),
                                                 &one_pixel.map);
  const double measured_rms = KeyframeCenterRms(measured.map, world);
  const double one_pixel_rms = KeyframeCenterRms(one_pixel.map, world);
  // The outliers pull the first solve, so the σ comes out above the inliers' 0.1 px
  // (measured 0.16) but well below the 1-px unit.
  EXPECT_GT(measured_summary.pixel_sigma_measured, 0.1);
  EXPECT_LT(measured_summary.pixel_sigma_measured, 0.2);
  // Measured: 428 against 61 rejected, RMS 1.2 against 3.1 mm.
  EXPECT_GT(measured_summary.num_outliers_removed, 4 * one_pixel_summary.num_outliers_removed);
  EXPECT_LT(measured_rms, 0.6 * one_pixel_rms) << "one-pixel unit " << one_pixel_rms;
}

// Images good to 0.1 px (few landmarks) and frame normals good to 3°: weighing the normal
// terms λ = 1 / σ_n² against reprojection residuals whitened for 1 px would trust the
// normals some 70 times more than the images warrant (measured σ 0.12 px). With the measured σ they weigh λ σ², and
// the keyframes' tilt follows the images rather than the normals' noise.
TEST(BundleAdjuster, NormalTermsWeighAgainstTheMeasuredPixelSigma) {
  SyntheticBaWorldOptions world_options;
  world_options.pixel_noise = 0.1;
  world_options.normal_noise_deg = 3.0;
  world_options.landmarks_per_m2 = 0.5;
  const SyntheticBaWorld world = MakeSyntheticBaWorld(world_options);
  BaOptions options;
  options.normal_weight_mode = NormalWeightMode::kFixed;
  options.normal_weight = 1.0 / std::pow(3.0 * kDeg, 2);  // 1 / σ_n²
  SyntheticBaWorld measured = world;
  const BaSummary summary =
      BundleAdjuster(options).Solve(BaProblemConfig::AllKeyframes(measured.map), &measured.map);
  EXPECT_NEAR(summary.normal_weight_in_solve,
              options.normal_weight * std::pow(summary.pixel_sigma_measured, 2),
              1e-9 * options.normal_weight);
  BaOptions one_pixel = options;
  one_pixel.measure_pixel_sigma = false;
  SyntheticBaWorld unscaled = world;
  const BaSummary unscaled_summary =
      BundleAdjuster(one_pixel).Solve(BaProblemConfig::AllKeyframes(unscaled.map), &unscaled.map);
  EXPECT_EQ(unscaled_summary.normal_weight_in_solve, options.normal_weight);
  // Measured: mean tilt error 0.26° against 0.51°, centre RMS 2.7 against 4.6 cm.
  const PoseErrors errors = ErrorsOf(measured.map, world, true);
  const PoseErrors unscaled_errors = ErrorsOf(unscaled.map, world, true);
  EXPECT_LT(errors.mean_tilt_rad, 0.7 * unscaled_errors.mean_tilt_rad);
  EXPECT_LT(KeyframeCenterRms(measured.map, world), 0.8 * KeyframeCenterRms(unscaled.map, world));
}

TEST(BundleAdjuster, NonKeyframesAreReestimatedAgainstTheOptimisedMap) {
  for (const double pixel_noise : {0.0, 0.5}) {
    SyntheticBaWorldOptions world_options;
    world_options.frames_between_keyframes = 2;
    world_options.num_keyframes = 12;
    world_options.pixel_noise = pixel_noise;
    world_options.normal_noise_deg = pixel_noise > 0 ? 0.2 : 0.0;
    world_options.roughness_m = pixel_noise > 0 ? 0.005 : 0.0;
    SyntheticBaWorld world = MakeSyntheticBaWorld(world_options);
    const RelativeErrors before = RelativeToPreviousKeyframe(world.map, world);
    ASSERT_GT(before.max_translation_m, 0.02);
    BaOptions options;
    options.function_tolerance = 1e-10;
    const BaSummary summary =
        BundleAdjuster(options).Solve(BaProblemConfig::AllKeyframes(world.map), &world.map);
    EXPECT_EQ(summary.num_keyframes, 12);
    EXPECT_EQ(summary.num_frames_refined, 22);
    EXPECT_EQ(summary.num_frames_interpolated, 0);
    // The keyframe chain itself drifts by a few cm over 10 m with this weak geometry (7-px
    // disparities, 0.9 m between keyframes), so judge each frame relative to its keyframe.
    const RelativeErrors after = RelativeToPreviousKeyframe(world.map, world);
    if (pixel_noise == 0.0) {
      EXPECT_LT(after.max_translation_m, 1e-6);
      EXPECT_LT(after.max_rotation_rad, 1e-6);
    } else {
      EXPECT_LT(after.max_translation_m, 0.35 * before.max_translation_m);
      EXPECT_LT(after.max_rotation_rad, 0.35 * before.max_rotation_rad);
    }
  }
}

TEST(BundleAdjuster, FramesWithoutObservationsFollowTheirKeyframes) {
  SyntheticBaWorldOptions world_options;
  world_options.frames_between_keyframes = 1;
  world_options.num_keyframes = 10;
  world_options.translation_noise_m = 0.0;
  world_options.rotation_noise_deg = 0.0;
  world_options.point_noise_m = 0.0;
  SyntheticBaWorld world = MakeSyntheticBaWorld(world_options);
  // No observations in the non-keyframes.
  world.map.observations.erase(
      std::remove_if(world.map.observations.begin(), world.map.observations.end(),
                     [&](const StereoObservation& o) { return !world.map.frames[o.frame_id].is_keyframe; }),
      world.map.observations.end());
  // A VO drift that grows with time, up to 1° and 8 cm at the last frame: the BA pulls the
  // keyframes back; frames between them must follow the interpolated correction.
  const int last = static_cast<int>(world.map.frames.size()) - 1;
  for (int i = 1; i <= last; ++i) {
    const double t = static_cast<double>(i) / last;
    const Rigid3d drift(
        Eigen::Quaterniond(Eigen::AngleAxisd(1.0 * kDeg * t, Eigen::Vector3d::UnitX())),
        Eigen::Vector3d(0.08 * t, 0.0, 0.0));
    world.map.frames[i].cam_from_world = world.map.frames[i].cam_from_world * drift.Inverse();
  }
  ASSERT_GT(ErrorsOf(world.map, world, false).max_center_m, 0.05);
  // One fixed λ for both solves: kAuto would (rightly) read the drift's 1° roll as correlated
  // normal error and weight the normals less than in the undrifted world, and this test is
  // about the frames between keyframes, not about λ.
  BaOptions options;
  options.normal_weight_mode = NormalWeightMode::kFixed;
  const BaSummary summary =
      BundleAdjuster(options).Solve(BaProblemConfig::AllKeyframes(world.map), &world.map);
  EXPECT_EQ(summary.num_frames_refined, 0);
  EXPECT_EQ(summary.num_frames_interpolated, 9);
  // The BA pulls the keyframes back to where it puts them without the drift (the
  // optimum of this noisy world); the others follow their keyframes.
  SyntheticBaWorld undrifted = MakeSyntheticBaWorld(world_options);
  BundleAdjuster(options).Solve(BaProblemConfig::AllKeyframes(undrifted.map), &undrifted.map);
  const PoseErrors keyframes = ErrorsOf(world.map, world, true);
  const PoseErrors others = ErrorsOf(world.map, world, false);
  EXPECT_NEAR(keyframes.max_center_m, ErrorsOf(undrifted.map, world, true).max_center_m, 0.002);
  EXPECT_LT(others.max_center_m, keyframes.max_center_m + 0.002);
  EXPECT_LT(others.max_rotation_rad, keyframes.max_rotation_rad + 0.02 * kDeg);
}

TEST(BundleAdjuster, DisconnectedSegmentsEachGetAGauge) {
  SyntheticBaWorld world = MakeSyntheticBaWorld(SyntheticBaWorldOptions{});
  // Cut every observation linking keyframes 0–9 with 10–19: a re-initialised second map.
  std::vector<int> first_segment_frame(world.map.landmarks.size(), -1);
  std::vector<StereoObservation> kept;
  for (const StereoObservation& observation : world.map.observations) {
    const int segment = observation.frame_id < 10 ? 0 : 1;
    int& owner = first_segment_frame[observation.landmark_id];
    if (owner < 0) owner = segment;
    if (owner == segment) kept.push_back(observation);
  }
  world.map.observations = kept;
  const Rigid3d segment_start = world.map.frames[10].cam_from_world;
  const BaSummary summary =
      BundleAdjuster(BaOptions{}).Solve(BaProblemConfig::AllKeyframes(world.map), &world.map);
  EXPECT_EQ(summary.num_constant_keyframes, 2);
  EXPECT_TRUE(summary.IsSolutionUsable());
  EXPECT_EQ(world.map.frames[10].cam_from_world.translation, segment_start.translation);
  EXPECT_EQ(world.map.frames[10].cam_from_world.rotation.coeffs(), segment_start.rotation.coeffs());
}

TEST(BundleAdjuster, ResultsDoNotDependOnThreadCount) {
  SyntheticBaWorldOptions world_options;
  world_options.frames_between_keyframes = 2;  // non-keyframes: the re-estimation runs too
  world_options.num_keyframes = 10;
  SparseMap results[2];
  for (int run = 0; run < 2; ++run) {
    SyntheticBaWorld world = MakeSyntheticBaWorld(world_options);
    BaOptions options;
    options.num_threads = run == 0 ? 1 : 3;
    options.frame_threads = 0;  // the frame re-estimation on num_threads threads too
    BundleAdjuster(options).Solve(BaProblemConfig::AllKeyframes(world.map), &world.map);
    results[run] = world.map;
  }
  ASSERT_EQ(results[0].frames.size(), results[1].frames.size());
  for (size_t i = 0; i < results[0].frames.size(); ++i) {
    const Rigid3d& a = results[0].frames[i].cam_from_world;
    const Rigid3d& b = results[1].frames[i].cam_from_world;
    EXPECT_EQ(std::memcmp(a.rotation.coeffs().data(), b.rotation.coeffs().data(), 4 * sizeof(double)), 0);
    EXPECT_EQ(std::memcmp(a.translation.data(), b.translation.data(), 3 * sizeof(double)), 0);
  }
  ASSERT_EQ(results[0].observations.size(), results[1].observations.size());
}


// Streams a vector's observations a few at a time (chunks need not end at frame boundaries).
class VectorObservationSource : public ObservationSource {
 public:
  VectorObservationSource(std::vector<StereoObservation> observations, size_t chunk)
      : observations_(std::move(observations)), chunk_(chunk) {}
  bool Next(std::vector<StereoObservation>* observations) override {
    observations->clear();
    for (size_t i = 0; i < chunk_ && next_ < observations_.size(); ++i) {
      observations->push_back(observations_[next_++]);
    }
    return !observations->empty();
  }

 private:
  std::vector<StereoObservation> observations_;
  size_t chunk_;
  size_t next_ = 0;
};

bool SameBits(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return std::memcmp(a.data(), b.data(), 3 * sizeof(double)) == 0;
}

// A world with non-keyframes, keyframe outliers and non-keyframe outliers (some frames with
// too few inliers), its observations in frame order as the VO writes them.
SparseMap StreamingTestMap() {
  SyntheticBaWorldOptions world_options;
  world_options.frames_between_keyframes = 2;
  world_options.num_keyframes = 12;
  SparseMap map = MakeSyntheticBaWorld(world_options).map;
  std::stable_sort(map.observations.begin(), map.observations.end(),
                   [](const StereoObservation& a, const StereoObservation& b) {
                     return a.frame_id < b.frame_id;
                   });
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  for (StereoObservation& observation : map.observations) {
    // Every match of frame 4 is wrong, so it keeps its interpolated pose.
    const double rate = observation.frame_id == 4 ? 1.0 : 0.08;
    if (uniform(rng) >= rate) continue;
    // A wrong match: 10-40 px away in a random direction (no pose can explain them all).
    const double angle = 2 * M_PI * uniform(rng);
    const double radius = 10.0 + 30.0 * uniform(rng);
    observation.measurement +=
        Eigen::Vector3d(radius * std::cos(angle), radius * std::sin(angle), radius * std::cos(angle));
  }
  return map;
}

TEST(BundleAdjuster, StreamedObservationsGiveBitIdenticalResults) {
  for (const int run : {0, 1, 2}) {
    const int threads = run == 1 ? 3 : 1;
    BaOptions options;
    options.num_threads = threads;
    options.frame_threads = 0;  // the frame re-estimation on num_threads threads too
    if (run == 2) {  // segmented: 12 keyframes in [0,5) [3,8) [6,11) [9,12)
      options.segment_min_keyframes = 10;
      options.segment_keyframes = 5;
      options.segment_overlap_keyframes = 2;
      options.segment_fixed_keyframes = 1;
    }
    SparseMap whole = StreamingTestMap();
    const BaSummary expected =
        BundleAdjuster(options).Solve(BaProblemConfig::AllKeyframes(whole), &whole);
    ASSERT_GT(expected.num_outliers_removed, 0);
    ASSERT_GT(expected.num_frame_outliers_removed, 0);
    ASSERT_GT(expected.num_frames_refined, 0);
    ASSERT_GT(expected.num_frames_interpolated, 0);

    const SparseMap input = StreamingTestMap();
    SparseMap streamed = input;
    streamed.observations.clear();
    for (const StereoObservation& observation : input.observations) {
      if (input.frames[observation.frame_id].is_keyframe) streamed.observations.push_back(observation);
    }
    VectorObservationSource source(input.observations, 37);
    std::vector<char> rejected;
    const BaSummary summary = BundleAdjuster(options).Solve(
        BaProblemConfig::AllKeyframes(streamed), &streamed, &source, &rejected);

    ASSERT_EQ(rejected.size(), input.observations.size());
    std::vector<StereoObservation> kept;
    for (size_t i = 0; i < rejected.size(); ++i) {
      if (!rejected[i]) kept.push_back(input.observations[i]);
    }
    ASSERT_EQ(kept.size(), whole.observations.size());
    for (size_t i = 0; i < kept.size(); ++i) {
      EXPECT_EQ(kept[i].frame_id, whole.observations[i].frame_id);
      EXPECT_EQ(kept[i].landmark_id, whole.observations[i].landmark_id);
    }
    for (size_t i = 0; i < whole.frames.size(); ++i) {
      const Rigid3d& a = whole.frames[i].cam_from_world;
      const Rigid3d& b = streamed.frames[i].cam_from_world;
      EXPECT_EQ(std::memcmp(a.rotation.coeffs().data(), b.rotation.coeffs().data(),
                            4 * sizeof(double)), 0) << "frame " << i;
      EXPECT_TRUE(SameBits(a.translation, b.translation)) << "frame " << i;
    }
    for (size_t i = 0; i < whole.landmarks.size(); ++i) {
      EXPECT_TRUE(SameBits(whole.landmarks[i].point_in_world, streamed.landmarks[i].point_in_world));
      EXPECT_EQ(whole.landmarks[i].valid, streamed.landmarks[i].valid);
    }
    EXPECT_TRUE(SameBits(whole.normal_in_world, streamed.normal_in_world));
    EXPECT_EQ(summary.final_cost, expected.final_cost);
    EXPECT_EQ(summary.num_outliers_removed, expected.num_outliers_removed);
    EXPECT_EQ(summary.num_frames_refined, expected.num_frames_refined);
    EXPECT_EQ(summary.num_frames_interpolated, expected.num_frames_interpolated);
    EXPECT_EQ(summary.num_frame_outliers_removed, expected.num_frame_outliers_removed);
    EXPECT_EQ(summary.num_landmarks_invalidated, expected.num_landmarks_invalidated);
    EXPECT_EQ(summary.num_segments, run == 2 ? 4 : 1);
  }
}

BaOptions SegmentedOptions() {
  BaOptions options;
  options.segment_min_keyframes = 40;
  options.segment_keyframes = 20;
  options.segment_overlap_keyframes = 6;
  options.segment_fixed_keyframes = 2;
  return options;
}

// A long flight solved in overlapping segments ([0,20) [14,34) [28,48) [42,60)) is as good
// as the one solve: each segment's anchors carry the previous solution on, so there is no
// jump at the joins, and the errors stay those of the noise.
// With the measured pixel σ (the default) every segment measures its own, and the normal
// terms' weight follows it; the σ's differ by their noise, which moves the weakly determined
// drift of an open chain: the segments are then as accurate as the one solve but do not
// follow its drift as closely (2.8 of 9.3 cm apart), so that is checked at a fixed σ.
void CheckSegmentedAgainstWhole(bool measure_pixel_sigma) {
  SCOPED_TRACE(measure_pixel_sigma ? "measured pixel sigma" : "fixed pixel sigma");
  SyntheticBaWorldOptions world_options;
  world_options.num_keyframes = 60;
  world_options.frames_between_keyframes = 1;
  world_options.seed = 7;
  BaOptions whole_options;
  whole_options.measure_pixel_sigma = measure_pixel_sigma;
  BaOptions segmented_options = SegmentedOptions();
  segmented_options.measure_pixel_sigma = measure_pixel_sigma;
  SyntheticBaWorld whole = MakeSyntheticBaWorld(world_options);
  const BaSummary whole_summary =
      BundleAdjuster(whole_options).Solve(BaProblemConfig::AllKeyframes(whole.map), &whole.map);
  SyntheticBaWorld segmented = MakeSyntheticBaWorld(world_options);
  const PoseErrors before = ErrorsOf(segmented.map, segmented, true);
  const BaSummary summary = BundleAdjuster(segmented_options)
                                .Solve(BaProblemConfig::AllKeyframes(segmented.map), &segmented.map);
  EXPECT_EQ(whole_summary.num_segments, 1);
  EXPECT_EQ(summary.num_segments, 4);
  EXPECT_TRUE(summary.IsSolutionUsable());
  EXPECT_EQ(summary.num_keyframes, 60);
  EXPECT_EQ(summary.num_constant_keyframes, 1);  // the gauge; anchors are not counted
  EXPECT_EQ(summary.num_landmarks, whole_summary.num_landmarks);
  // The overlaps' residuals are in two problems.
  EXPECT_GT(summary.num_stereo_residuals, whole_summary.num_stereo_residuals);
  EXPECT_EQ(summary.num_normal_residuals, 60 + 3 * 6);
  // Each segment starts where the previous one left the trajectory (the later keyframes
  // carried along): its first solve starts near the whole solve's cost (here 1.03 times,
  // overlaps included; 1.09 with the later keyframes left at the VO's poses).
  EXPECT_LT(summary.initial_cost, 1.05 * whole_summary.initial_cost);

  // An open chain with one gauge drifts with the noise (here ~9 cm over 35 m, the whole
  // solve too); the segments must follow the whole solve, not the truth.
  const PoseErrors whole_keyframes = ErrorsOf(whole.map, whole, true);
  const PoseErrors keyframes = ErrorsOf(segmented.map, segmented, true);
  const PoseErrors whole_frames = ErrorsOf(whole.map, whole, false);
  const PoseErrors frames = ErrorsOf(segmented.map, segmented, false);
  ASSERT_GT(before.max_center_m, 0.03);
  EXPECT_LT(keyframes.max_center_m, 1.1 * whole_keyframes.max_center_m + 0.002);
  EXPECT_LT(keyframes.max_rotation_rad, 1.1 * whole_keyframes.max_rotation_rad + 0.01 * kDeg);
  EXPECT_LT(keyframes.mean_tilt_rad, 1.1 * whole_keyframes.mean_tilt_rad + 0.01 * kDeg);
  EXPECT_LT(frames.max_center_m, 1.1 * whole_frames.max_center_m + 0.002);
  double max_difference_m = 0.0;
  for (size_t i = 0; i < segmented.map.frames.size(); ++i) {
    max_difference_m = std::max(max_difference_m, CenterError(segmented.map.frames[i].cam_from_world,
                                                               whole.map.frames[i].cam_from_world));
  }
  // Fixed σ: measured 1.3 of 9.4 cm.
  if (!measure_pixel_sigma) {
    EXPECT_LT(max_difference_m, 0.2 * whole_keyframes.max_center_m);
  }
  // No jump at the joins: consecutive keyframes' relative poses are as accurate as in the
  // whole solve.
  auto max_step_error = [](const SyntheticBaWorld& world) {
    double error = 0.0;
    for (int k = 2; k < static_cast<int>(world.map.frames.size()); k += 2) {
      const Rigid3d estimated =
          world.map.frames[k].cam_from_world * world.map.frames[k - 2].cam_from_world.Inverse();
      const Rigid3d truth =
          world.truth.frames[k].cam_from_world * world.truth.frames[k - 2].cam_from_world.Inverse();
      error = std::max(error, (estimated.translation - truth.translation).norm());
    }
    return error;
  };
  EXPECT_LT(max_step_error(segmented), 1.2 * max_step_error(whole) + 0.001);
}

TEST(BundleAdjuster, SegmentedSolveMatchesTheWholeSolve) {
  CheckSegmentedAgainstWhole(false);
  CheckSegmentedAgainstWhole(true);
}

// A flight over the same road and back (the replays of the memory benchmark): keyframes
// 0..29 fly out, 30..59 fly the same poses back and re-observe the same landmarks (fresh
// pixel noise), the way the VO re-associates landmarks across passes. The way back starts
// with a drift of up to 6 cm, which the landmarks of the way out must take out.
SyntheticBaWorld MakeBackAndForthWorld() {
  SyntheticBaWorldOptions options;
  options.num_keyframes = 30;
  options.seed = 11;
  const SyntheticBaWorld one_way = MakeSyntheticBaWorld(options);
  SyntheticBaWorld world = one_way;
  std::mt19937 rng(23);
  std::normal_distribution<double> gauss(0.0, 1.0);
  const int pass = static_cast<int>(one_way.truth.frames.size());
  for (int j = 0; j < pass; ++j) {
    const int source = pass - 1 - j;
    MapFrame frame = one_way.truth.frames[source];
    frame.frame_index = pass + j;
    frame.timestamp_s = 0.1 * (pass + j);
    world.truth.frames.push_back(frame);
    Rigid3d world_from_cam = frame.cam_from_world.Inverse();
    world_from_cam.rotation = world_from_cam.rotation * testing::SmallRotation(&rng, 0.3 * kDeg);
    world_from_cam.translation += Eigen::Vector3d(0.0, 0.002, 0.001) * (j + 1) +
                                  0.01 * Eigen::Vector3d(gauss(rng), gauss(rng), gauss(rng));
    frame.cam_from_world = world_from_cam.Inverse();
    world.map.frames.push_back(frame);
    for (const StereoObservation& seen : one_way.truth.observations) {
      if (seen.frame_id != source) continue;
      StereoObservation observation = seen;
      observation.frame_id = pass + j;
      const Eigen::Vector3d exact = world.truth.rig.ProjectStereo(
          one_way.truth.frames[source].cam_from_world *
          one_way.truth.landmarks[seen.landmark_id].point_in_world);
      const double sigma = options.pixel_noise * std::pow(1.2, observation.octave);
      observation.measurement = exact + sigma * Eigen::Vector3d(gauss(rng), gauss(rng), gauss(rng));
      world.truth.observations.push_back(observation);
      world.map.observations.push_back(observation);
    }
  }
  return world;
}

// RMS reprojection error (pixels, the three coordinates) of the observations of frames
// [first, end) at the map's poses and landmarks.
double ReprojectionRms(const SparseMap& map, int first, int end) {
  double sum = 0.0;
  int count = 0;
  for (const StereoObservation& observation : map.observations) {
    if (observation.frame_id < first || observation.frame_id >= end) continue;
    const Eigen::Vector3d predicted = map.rig.ProjectStereo(
        map.frames[observation.frame_id].cam_from_world *
        map.landmarks[observation.landmark_id].point_in_world);
    sum += (predicted - observation.measurement).squaredNorm();
    count += 3;
  }
  return std::sqrt(sum / count);
}

// The segments of the back-and-forth flight ([0,20) [14,34) [28,48) [42,60)) see landmarks
// that the way out optimised and that keyframes before them also see. Those stay where the
// earlier segment put them: re-fitted to the way back alone, they would follow its drift
// away from the way out's keyframes (what doubled the ATE of the 5400-frame replay).
TEST(BundleAdjuster, SegmentedSolveHoldsLandmarksThatEarlierPassesSee) {
  SyntheticBaWorld whole = MakeBackAndForthWorld();
  const BaSummary whole_summary =
      BundleAdjuster(BaOptions{}).Solve(BaProblemConfig::AllKeyframes(whole.map), &whole.map);
  SyntheticBaWorld segmented = MakeBackAndForthWorld();
  const PoseErrors before = ErrorsOf(segmented.map, segmented, true);
  const BaSummary summary = BundleAdjuster(SegmentedOptions())
                                .Solve(BaProblemConfig::AllKeyframes(segmented.map), &segmented.map);
  ASSERT_EQ(summary.num_segments, 4);
  ASSERT_GT(before.max_center_m, 0.06);
  EXPECT_TRUE(summary.IsSolutionUsable());
  EXPECT_LE(summary.num_outliers_removed, 3);  // measured 1 (the one solve: 0)

  // The way out's observations still fit the final map nearly as well as in the one solve
  // (measured 1.12 times its RMS; 1.49 times with the way out's landmarks re-fitted to the
  // way back). The way back fits less well than in the one solve (1.20 times; a segment
  // cannot move the way out's landmarks), and lies on the way out as well as there.
  const double whole_out_rms = ReprojectionRms(whole.map, 0, 30);
  EXPECT_LT(ReprojectionRms(segmented.map, 0, 30), 1.25 * whole_out_rms)
      << "one solve " << whole_out_rms;
  const double whole_back_rms = ReprojectionRms(whole.map, 30, 60);
  EXPECT_LT(ReprojectionRms(segmented.map, 30, 60), 1.3 * whole_back_rms)
      << "one solve " << whole_back_rms;
  const PoseErrors whole_errors = ErrorsOf(whole.map, whole, true);
  const PoseErrors errors = ErrorsOf(segmented.map, segmented, true);
  EXPECT_LT(errors.max_center_m, 1.2 * whole_errors.max_center_m + 0.002)
      << "one solve " << whole_errors.max_center_m << " segmented " << errors.max_center_m      << "one solve " << whole_errors.max_center_m;
}

TEST(BundleAdjuster, SegmentedSolveDoesNotDependOnThreadCount) {
  SyntheticBaWorldOptions world_options;
  world_options.num_keyframes = 45;
  world_options.frames_between_keyframes = 1;
  SparseMap results[2];
  for (int run = 0; run < 2; ++run) {
    SyntheticBaWorld world = MakeSyntheticBaWorld(world_options);
    BaOptions options = SegmentedOptions();
    options.num_threads = run == 0 ? 1 : 3;
    options.frame_threads = 0;  // the frame re-estimation on num_threads threads too
    const BaSummary summary =
        BundleAdjuster(options).Solve(BaProblemConfig::AllKeyframes(world.map), &world.map);
    EXPECT_EQ(summary.num_segments, 3);
    results[run] = world.map;
  }
  for (size_t i = 0; i < results[0].frames.size(); ++i) {
    const Rigid3d& a = results[0].frames[i].cam_from_world;
    const Rigid3d& b = results[1].frames[i].cam_from_world;
    EXPECT_EQ(std::memcmp(a.rotation.coeffs().data(), b.rotation.coeffs().data(), 4 * sizeof(double)), 0);
    EXPECT_TRUE(SameBits(a.translation, b.translation));
  }
}

TEST(BundleAdjuster, StreamedSolveRejectsAStreamOutOfFrameOrderOrNotMatchingTheMap) {
  const SparseMap input = StreamingTestMap();
  SparseMap keyframes_only = input;
  keyframes_only.observations.clear();
  for (const StereoObservation& observation : input.observations) {
    if (input.frames[observation.frame_id].is_keyframe) {
      keyframes_only.observations.push_back(observation);
    }
  }
  std::vector<char> rejected;
  {
    std::vector<StereoObservation> reversed(input.observations.rbegin(), input.observations.rend());
    VectorObservationSource source(reversed, 50);
    SparseMap map = keyframes_only;
    EXPECT_THROW(BundleAdjuster(BaOptions{}).Solve(BaProblemConfig::AllKeyframes(map), &map,
                                                   &source, &rejected),
                 std::invalid_argument);
  }
  {
    // The map holds every observation, not just the problem frames'.
    VectorObservationSource source(input.observations, 50);
    SparseMap map = input;
    EXPECT_THROW(BundleAdjuster(BaOptions{}).Solve(BaProblemConfig::AllKeyframes(map), &map,
                                                   &source, &rejected),
                 std::invalid_argument);
  }
}

TEST(BundleAdjuster, SummaryJsonHasTheReportFields) {
  SyntheticBaWorldOptions world_options;
  world_options.num_keyframes = 5;
  SyntheticBaWorld world = MakeSyntheticBaWorld(world_options);
  const BaSummary summary =
      BundleAdjuster(BaOptions{}).Solve(BaProblemConfig::AllKeyframes(world.map), &world.map);
  const nlohmann::ordered_json json = BaSummaryToJson(summary);
  for (const char* key : {"initial_cost", "final_cost", "iterations", "total_time_s",
                          "outliers_removed", "normal_in_world_before", "normal_in_world_after"}) {
    EXPECT_TRUE(json.contains(key)) << key;
  }
  EXPECT_EQ(json["residuals"]["ground_normal"].get<int>(), 5);
  EXPECT_EQ(json["normal_in_world_after"].size(), 3u);
}

TEST(BundleAdjuster, RejectsConfigOutsideTheMap) {
  SyntheticBaWorldOptions world_options;
  world_options.num_keyframes = 3;
  SyntheticBaWorld world = MakeSyntheticBaWorld(world_options);
  BaProblemConfig config;
  config.AddFrame(7);
  EXPECT_THROW(BundleAdjuster(BaOptions{}).Solve(config, &world.map), std::invalid_argument);
}

TEST(BaOptions, JsonRoundTripAndStrictKeys) {
  BaOptions options;
  options.reprojection_loss = BaLoss::kCauchy;
  options.linear_solver = BaLinearSolver::kIterativeSchur;
  options.normal_weight = 0.0;
  options.num_threads = 3;
  BaOptions read;
  BaOptionsFromJson(nlohmann::json(BaOptionsToJson(options)), "test", &read);
  EXPECT_EQ(read.reprojection_loss, BaLoss::kCauchy);
  EXPECT_EQ(read.linear_solver, BaLinearSolver::kIterativeSchur);
  EXPECT_EQ(read.normal_weight, 0.0);
  EXPECT_EQ(read.num_threads, 3);
  EXPECT_EQ(nlohmann::json(BaOptionsToJson(read)), nlohmann::json(BaOptionsToJson(options)));

  BaOptions target;
  try {
    BaOptionsFromJson(nlohmann::json{{"normal_wieght", 1.0}}, "config.json: section 'ba'", &target);
    ADD_FAILURE() << "unknown key accepted";
  } catch (const InputError& error) {
    EXPECT_THAT(error.what(), ::testing::HasSubstr("normal_wieght"));
  }
  EXPECT_THROW(BaOptionsFromJson(nlohmann::json{{"linear_solver", "dense"}}, "c", &target),
               InputError);
  EXPECT_THROW(BaOptionsFromJson(nlohmann::json{{"normal_weight", -1.0}}, "c", &target),
               InputError);
  EXPECT_EQ(ParseBaLoss(ToString(BaLoss::kHuber), "c"), BaLoss::kHuber);
  EXPECT_THROW(BaOptionsFromJson(nlohmann::json{{"segment_overlap_keyframes", 500}}, "c", &target),
               InputError);
  EXPECT_THROW(BaOptionsFromJson(nlohmann::json{{"segment_fixed_keyframes", 0}}, "c", &target),
               InputError);
  EXPECT_THROW(BaOptionsFromJson(nlohmann::json{{"segment_min_keyframes", -1}}, "c", &target),
               InputError);
}

}  // namespace
}  // namespace pavemap
