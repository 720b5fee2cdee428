#include "vo/pose_optimizer.h"

#include <ceres/ceres.h>

#include <cmath>
#include <memory>
#include <vector>

#include "ba/cost_functions.h"
#include "ba/pose_parameterization.h"

namespace pavemap {
namespace {

// χ² value of one observation at the given pose (whitened squared residual norm).
double ChiSquare(const StereoRig& rig, const PoseObservation& observation, double sqrt_weight,
                 double disparity_weight, const Rigid3d& cam_from_world) {
  const Eigen::Vector3d point_in_cam = cam_from_world * observation.point_in_world;
  if (point_in_cam.z() <= 1e-9) return std::numeric_limits<double>::infinity();
  return ReprojectionChiSquare(rig, observation.measurement, observation.has_right, point_in_cam,
                               sqrt_weight, disparity_weight);
}

}  // namespace

PoseOptimizationResult OptimizePose(const StereoRig& rig,
                                    const std::vector<PoseObservation>& observations,
                                    const FrameGroundNormal* ground,
                                    const Eigen::Vector3d& normal_in_world,
                                    const PoseOptimizerOptions& options, Rigid3d* cam_from_world,
                                    std::vector<bool>* inliers) {
  PoseOptimizationResult result;
  const int n = static_cast<int>(observations.size());
  inliers->assign(n, true);
  std::vector<double> sqrt_weights(n);
  for (int i = 0; i < n; ++i) {
    sqrt_weights[i] = PyramidLevelSqrtWeight(observations[i].octave, options.scale_factor);
  }
  const bool use_normal = ground != nullptr && ground->valid && options.normal_weight > 0.0;
  result.used_normal = use_normal;
  const double huber_stereo = std::sqrt(options.chi2_stereo);
  const double huber_mono = std::sqrt(options.chi2_mono);

  ceres::Solver::Options solver_options;
  solver_options.linear_solver_type = ceres::DENSE_QR;
  solver_options.max_num_iterations = options.iterations_per_round;
  solver_options.num_threads = 1;
  solver_options.logging_type = ceres::SILENT;
  solver_options.minimizer_progress_to_stdout = false;
  solver_options.function_tolerance = 1e-8;
  solver_options.parameter_tolerance = 1e-10;

  // One loss object per kind and one cost function per observation, made once and shared by
  // the rounds (the problem owns neither), and no per-block safety checks (the blocks are
  // distinct by construction): the tracker runs this for every frame, and the per-round
  // allocations and ownership-set insertions were 4 % of the VO's CPU (600 frames of the 60 s
  // s12: 25.1 -> 24.0 s). The same problem and solution as one built from scratch per round.
  ceres::HuberLoss stereo_loss(huber_stereo);
  ceres::HuberLoss mono_loss(huber_mono);
  ceres::ScaledLoss normal_loss(new ceres::HuberLoss(options.normal_huber), options.normal_weight,
                                ceres::TAKE_OWNERSHIP);
  std::vector<std::unique_ptr<ceres::CostFunction>> costs(n);
  std::unique_ptr<ceres::CostFunction> normal_cost;
  ceres::Problem::Options problem_options;
  problem_options.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  problem_options.cost_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  problem_options.disable_all_safety_checks = true;

  const int rounds = std::max(1, options.rounds);
  for (int round = 0; round < rounds; ++round) {
    ceres::Problem problem(problem_options);
    AddPoseParameterBlocks(&problem, cam_from_world);
    int num_residuals = 0;
    // The last round runs without the robust loss: the outliers are gone by then.
    const bool robust = round + 1 < rounds;
    for (int i = 0; i < n; ++i) {
      if (!(*inliers)[i]) continue;
      const PoseObservation& observation = observations[i];
      if (costs[i] == nullptr) {
        costs[i].reset(observation.has_right
                           ? StereoReprojectionPoseOnlyCost::Create(
                                 rig, observation.measurement, observation.point_in_world,
                                 sqrt_weights[i], options.disparity_weight)
                           : MonoReprojectionPoseOnlyCost::Create(
                                 rig, observation.measurement.head<2>(),
                                 observation.point_in_world, sqrt_weights[i]));
      }
      ceres::LossFunction* loss =
          robust ? (observation.has_right ? static_cast<ceres::LossFunction*>(&stereo_loss)
                                          : &mono_loss)
                 : nullptr;
      problem.AddResidualBlock(costs[i].get(), loss, Rotation(cam_from_world),
                               Translation(cam_from_world));
      ++num_residuals;
    }
    if (use_normal) {
      if (normal_cost == nullptr) {
        normal_cost.reset(
            GroundNormalFixedWorldCost::Create(ground->normal_in_cam, normal_in_world));
      }
      problem.AddResidualBlock(normal_cost.get(), &normal_loss, Rotation(cam_from_world));
    }
    if (num_residuals == 0 && !use_normal) break;
    if (num_residuals == 0) {
      // Only the normal factor: translation is unobserved, hold it.
      problem.SetParameterBlockConstant(Translation(cam_from_world));
    }
    ceres::Solver::Summary summary;
    ceres::Solve(solver_options, &problem, &summary);
    result.final_cost = summary.final_cost;

    int num_inliers = 0;
    for (int i = 0; i < n; ++i) {
      const double chi2 = ChiSquare(rig, observations[i], sqrt_weights[i], options.disparity_weight,
                                    *cam_from_world);
      const double threshold = observations[i].has_right ? options.chi2_stereo : options.chi2_mono;
      (*inliers)[i] = chi2 <= threshold;
      if ((*inliers)[i]) ++num_inliers;
    }
    result.num_inliers = num_inliers;
    if (num_inliers < 3 && !use_normal) break;
  }
  cam_from_world->rotation.normalize();
  return result;
}

}  // namespace pavemap
