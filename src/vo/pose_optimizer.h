#pragma once

// Pose-only optimisation of one frame (paper Eq. 7): stereo (u_l, v, u_r) or mono (u_l, v)
// reprojection residuals of known landmarks with Huber loss and pyramid-level weights, plus
// λ · the frame's ground-normal residual against a fixed n_w. Outliers are found by the χ²
// test over several rounds (ORB-SLAM style: an outlier of one round may come back in the
// next, since the pose moved).

#include <Eigen/Core>
#include <vector>

#include "ba/sparse_map.h"
#include "core/rigid3d.h"
#include "core/stereo_rig.h"

namespace pavemap {

struct PoseObservation {
  Eigen::Vector3d point_in_world = Eigen::Vector3d::Zero();
  // (u_left, v, u_right); u_right is ignored when has_right is false.
  Eigen::Vector3d measurement = Eigen::Vector3d::Zero();
  bool has_right = true;
  int octave = 0;
};

struct PoseOptimizerOptions {
  // Rounds of (solve, χ² classification) and solver iterations per round.
  int rounds = 4;
  int iterations_per_round = 10;
  // χ² thresholds at 95 % for 1-px sigma: 3 dof (stereo), 2 dof (mono).
  double chi2_stereo = 7.815;
  double chi2_mono = 5.991;
  // Weight of the stereo residual's disparity term (cost_functions.h StereoResidual): 0 for the
  // residual (u_l, v, u_r).
  double disparity_weight = 0.0;
  // Scale between pyramid levels (weights are 1 / scale^(2·octave)).
  double scale_factor = 1.2;
  // λ of Eq. 7 (0 disables the normal factor) and the Huber scale of the normal residual,
  // whose norm is about the angle between R n_w and n_k in radians.
  double normal_weight = 0.0;
  double normal_huber = 0.035;
};

struct PoseOptimizationResult {
  int num_inliers = 0;
  bool used_normal = false;
  double final_cost = 0.0;
};

// Refines *cam_from_world in place from its current value. `inliers` (resized to the number of
// observations) tells which passed the final χ² test. `ground` may be null or invalid.
PoseOptimizationResult OptimizePose(const StereoRig& rig,
                                    const std::vector<PoseObservation>& observations,
                                    const FrameGroundNormal* ground,
                                    const Eigen::Vector3d& normal_in_world,
                                    const PoseOptimizerOptions& options, Rigid3d* cam_from_world,
                                    std::vector<bool>* inliers);

}  // namespace pavemap
