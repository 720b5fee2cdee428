#pragma once

// How the full bundle adjustment solves (JSON section "ba" of the pipeline configuration).
// What is free in a problem (gauge, normal terms, n_w) is BaProblemConfig in bundle_adjuster.h.

#include <nlohmann/json_fwd.hpp>

#include <string>

#include "ba/normal_weight.h"

namespace pavemap {

// Robust loss ρ on a residual block's squared norm.
enum class BaLoss {
  kTrivial,  // plain least squares
  kHuber,
  kCauchy,
};
const char* ToString(BaLoss loss);
// Throws InputError naming `context` for an unknown name ("trivial", "huber", "cauchy").
BaLoss ParseBaLoss(const std::string& name, const std::string& context);

// Linear solver of the Levenberg–Marquardt steps (both exploit the landmark/pose structure).
enum class BaLinearSolver {
  kAuto,            // SPARSE_SCHUR up to iterative_schur_min_keyframes, ITERATIVE_SCHUR above
  kSparseSchur,     // exact sparse Cholesky of the reduced camera system
  kIterativeSchur,  // conjugate gradients on it, SCHUR_JACOBI preconditioner
};
const char* ToString(BaLinearSolver solver);
BaLinearSolver ParseBaLinearSolver(const std::string& name, const std::string& context);

struct BaOptions {
  // Robust loss on the stereo/mono reprojection residuals, and its scale in units of the
  // pixel σ below. sqrt(7.815): the 95 % χ² bound of a 3-dof residual, as ORB-SLAM2's BA.
  BaLoss reprojection_loss = BaLoss::kHuber;
  double reprojection_loss_scale = 2.7955;

  // σ of one whitened reprojection residual component (pixels at pyramid level 0): the unit
  // of reprojection_loss_scale, chi2_stereo and chi2_mono. ORB-SLAM2's thresholds are for
  // 1 px, which suits whole-pixel corners; the template-aligned features
  // (vo.align_tracked_features) fit their landmarks about 7 times better, and against them
  // 1-px bounds weight down and reject almost nothing.
  // With measure_pixel_sigma, pixel_sigma is the unit of each keyframe problem's first
  // solve; the χ² test, the second solve and the frame re-estimation then use
  // measured_sigma_factor times the σ measured from the first solve's residuals (robust:
  // their median, corrected for the parameters the solve fitted;
  // BaSummary::pixel_sigma_measured), clamped to [min_pixel_sigma, pixel_sigma].
  // - Why 2: the 95 % bounds at the σ itself would reject 5 % of the good observations by
  //   design; at twice it a Gaussian inlier fails the stereo test with probability < 1e-6
  //   (χ²(3) > 4 × 7.815), so only errors that are not noise are rejected. On the six 60 s
  //   benchmark flights, 2 gave a lower horizontal ATE than 4 on four (mean 7.2 against
  //   7.6 mm; the 1-px unit 8.4 mm; results/ba_pixel_sigma.md). Aligned features measure
  //   0.03–0.05 px there (unit 0.065–0.097 px), whole-pixel corners 0.25–0.27 px.
  // - The measurement only tightens: residuals larger than corners' come from outliers or
  //   model error as often as from noise, and the 1-px bounds are the tested loose end.
  // - min_pixel_sigma only guards against a σ of ~0 when nearly every residual vanishes (a
  //   noiseless synthetic world).
  // - The normal terms weigh λ σ² after the first solve (σ the measured one, not the unit):
  //   λ is the information of a normal residual, 1 / σ² that of a reprojection residual
  //   whitened for 1 px (BaSummary::normal_weight_in_solve).
  double pixel_sigma = 1.0;
  bool measure_pixel_sigma = true;
  double measured_sigma_factor = 2.0;
  double min_pixel_sigma = 0.01;

  // λ of paper Eq. 8: weight of each keyframe's ground-normal residual against the
  // reprojection residuals (same meaning and default as vo.normal_weight: about 1 / σ_n² for
  // a frame normal good to σ_n ≈ 0.5°). 0 = no normal terms: the plain stereo BA of the
  // ablation.
  double normal_weight = 10000.0;
  // kAuto: λ = 1 / (τ σ²) estimated from the problem keyframes' residuals against the mean
  // world normal (ba/normal_weight.h), so a road that is not one plane gets the weight its
  // correlated model error deserves; normal_weight is then used only when there are too few
  // keyframes for an estimate (and 0 still means no normal terms). kFixed: λ = normal_weight.
  NormalWeightMode normal_weight_mode = NormalWeightMode::kAuto;
  // Test first whether the flight's frame normals agree with its images under one n_w
  // (ba/normal_consistency.h): an image-only BA, then the normals' χ² against it per degree
  // of freedom. At most normal_test_max_chi2_per_dof, the BA with the normal factor follows;
  // above it (a road that bends away from n_w by more than the images' own tilt
  // uncertainty), the image-only BA is the result. Off: the factor is always used, as in the
  // paper. Only with normal_weight > 0.
  bool normal_test = true;
  // The normals' disagreement with the images may be at most this many times what their
  // own white noise explains (see normal_consistency.h for why it is not a significance
  // level).
  double normal_test_max_chi2_per_dof = 3.0;
  // Huber scale of the normal residual, whose norm is about the angle in radians.
  double normal_loss_scale = 0.035;
  // Ratio between pyramid levels of the features (features.scale_factor): an observation at
  // level o has the information weight 1 / scale_factor^(2 o).
  double pyramid_scale_factor = 1.2;

  // χ² rejection after the first solve (95 %, in units of the pixel σ² above): stereo
  // (3 dof) and mono (2 dof). Rejected observations are removed from the map and the
  // problem is solved again.
  bool reject_outliers = true;
  double chi2_stereo = 7.815;
  double chi2_mono = 5.991;
  // The stereo residual: 0 for (u_l, v, u_r), w > 0 for (u_l, v, w (u_l - u_r))
  // (cost_functions.h StereoResidual; the VO's vo.stereo_disparity_weight).
  double stereo_disparity_weight = 0.0;
  // A landmark enters the BA only when this many keyframes observe it (after rejection);
  // a landmark seen once constrains no pose.
  int min_landmark_keyframes = 2;

  // Solver.
  BaLinearSolver linear_solver = BaLinearSolver::kAuto;
  // kAuto switches to ITERATIVE_SCHUR from this many free keyframes on (the dense reduced
  // camera system of SPARSE_SCHUR grows with the covisibility, CG's memory does not).
  int iterative_schur_min_keyframes = 2000;
  // Segmented keyframe solve for long flights. Without loop closure the problem is banded
  // (keyframes far apart share no landmarks), but one solve of it grows faster than linearly
  // in time and linearly in memory (~1 KB per residual in Ceres). From
  // `segment_min_keyframes` problem keyframes on (0 = never), the keyframes are solved in
  // time-ordered segments of `segment_keyframes`, consecutive segments sharing
  // `segment_overlap_keyframes`, of which the first `segment_fixed_keyframes` are held at the
  // previous segment's solution (the rest of the overlap is re-optimised). Each segment
  // does the two solves and χ² tests; a landmark is optimised in every segment that has a
  // free keyframe seeing it (its last such segment has the final word); n_w is held at the
  // problem keyframes' mean world normal (when it would be free) so that every segment and
  // the frame re-estimation use one n_w; λ is estimated once over all keyframes.
  // 300 / 100 / 20: on the 5401-frame flight (1009 keyframes) about the ATE of one solve
  // (3-D RMSE 0.217 vs 0.227 m; with λ = 0 0.273 vs 0.262 m) at 314 instead of 1071 MiB.
  // The threshold is a memory bound: one solve costs ~1.05 MiB per keyframe (186 keyframes
  // 206 MiB, 383: 366, 1009: 1071), so below 400 keyframes (= one segment and its overlap)
  // it stays under ~430 MiB, below the map stage's peak, and segmenting would lower no
  // pipeline peak while costing up to 7 % ATE on flights split in two (results/memory.md);
  // from 400 on the BA never holds more than a 300-keyframe segment's problem (~310 MiB).
  int segment_min_keyframes = 400;
  int segment_keyframes = 300;
  int segment_overlap_keyframes = 100;
  int segment_fixed_keyframes = 20;
  // Levenberg–Marquardt iterations of each of the two solves.
  int max_num_iterations = 50;
  // 1e-6: the VO output is already near the optimum (60 s benchmark flight: cost 14839.6 ->
  // 14836.9); 1e-7 took 18 iterations instead of 15 for ATE changes of -3 to +2 % on three
  // flights, i.e. within the run-to-run noise of the convergence point (results/speed_map.md).
  double function_tolerance = 1e-6;
  double gradient_tolerance = 1e-10;
  double parameter_tolerance = 1e-8;
  // Threads of the non-keyframe re-estimation (frames are independent problems, so the
  // result does not depend on this) and, when `deterministic` is off, of Ceres. 0 = all cores.
  int num_threads = 0;
  // Run each Ceres solve on one thread. Ceres' multithreaded Schur elimination and gradient
  // sums add in scheduling order, so with several threads the full BA differs in the last
  // bits from run to run and between thread counts (measured: results/ba_scaling.md). Off
  // trades that for speed on large maps.
  bool deterministic = true;

  // After the full BA, re-estimate every non-keyframe pose against the optimised landmarks
  // (pose-only, with its normal factor and n_w constant).
  bool refine_non_keyframes = true;
  // Rounds of (solve, χ² test) and iterations per round of that re-estimation.
  int frame_rounds = 2;
  int frame_iterations = 10;
  // A non-keyframe is re-optimised only with this many inlier observations; otherwise it
  // keeps its pose relative to the neighbouring keyframes.
  int min_frame_observations = 15;
  // Threads of that re-estimation (0 = num_threads; the result does not depend on it). Each
  // frame's problem is some thousand small Ceres allocations, so this needs per-thread malloc
  // arenas (pipelines/main.cc keeps them): 1.2 s on 2 threads vs 2.15 s on 1 for the 1569
  // frames of the 60 s benchmark flight; with one arena for all threads two were slower
  // than one (3.2 s; results/speed_map.md).
  int frame_threads = 0;

  // Throws std::invalid_argument naming the field.
  void Check() const;
};

nlohmann::ordered_json BaOptionsToJson(const BaOptions& options);
// `context` names the source for messages, e.g. "config.json: section 'ba'".
void BaOptionsFromJson(const nlohmann::json& json, const std::string& context, BaOptions* options);

}  // namespace pavemap
