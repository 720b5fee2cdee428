#pragma once

// Do a flight's frame normals agree with its images under the one-world-normal model?
//
// The ground-normal factor assumes n_k = R_k n_w + noise. Whether that holds is a question
// the data can answer, with the innovation χ² of the normals against the image-only
// least-squares solution. With x0 the image-only optimum (stereo reprojection alone) and x1
// the optimum of images and normals together, both whitened (pixel σ_px from the
// reprojection residuals at x0, normal σ_n from the keyframe-to-keyframe differences of the
// normal residuals, which cancel a slowly bending road and a slowly drifting VO),
//
//     χ² = [Σ r_rep(x1)² − Σ r_rep(x0)²] / σ_px² + Σ r_n(x1)² / σ_n²
//
// is, for a linear model, exactly (z − H x0)ᵀ (H P0 Hᵀ + σ_n² I)⁻¹ (z − H x0): the normals'
// disagreement with the images, weighed by the images' own attitude uncertainty P0 (their
// tilt drift over the flight included) plus the normals' noise. Under the model its mean is
// the degrees of freedom, 2K − 2 for K keyframes (n_w's two are estimated), so χ² / dof is
// the factor by which the disagreement exceeds what noise and the images' uncertainty
// explain. A road that bends away from n_w by more than the images' tilt uncertainty makes
// it large; a VO whose tilt drifts over a plane does not, because P0 allows that drift.
//
// χ² / dof is used as that ratio, not as a significance test: with hundreds of keyframes a
// test at any usual level rejects deviations far too small to matter, and σ_n from
// consecutive keyframes misses the part of n_k's error that overlapping footprints share
// (the same asphalt), so on a plane χ² / dof sits somewhat above 1 (measured 1.2–1.9 on the
// planar flights at 2.5–3 m of results/normal_test.md; 11.7–28.0 on the curved roads).

#include <nlohmann/json_fwd.hpp>
#include <vector>

#include "ba/sparse_map.h"

namespace pavemap {

struct NormalConsistencyOptions {
  // Long flights are tested in consecutive segments of this many keyframes (0 = one
  // problem), each with its own n_w, so that memory stays that of one BA segment; the
  // segments' χ² and dof add up. A road whose planar pieces tilt against each other by more
  // than the VO drifts between segments is not caught by this; it is by one problem.
  int segment_keyframes = 300;
  // Iterations of each solve (the image-only polish of x0 and the joint solve).
  int max_iterations = 50;
  // Relative cost change that ends a solve. The χ² is a difference of costs of about the
  // number of reprojection residuals (10⁵–10⁶ in σ_px² units): 1e-6 of it moves χ² by less
  // than one unit (measured: 1e-9 and 1e-6 agree to 0.2 on a 556-dof test).
  double function_tolerance = 1e-6;
  double pyramid_scale_factor = 1.2;
  // The stereo residual's disparity weight (BaOptions::stereo_disparity_weight).
  double stereo_disparity_weight = 0.0;
  // The χ² / dof above which the caller leaves the factor out (0: no decision, every solve
  // runs to convergence). Given, the test stops as soon as the flight's χ² / dof is sure to
  // exceed it: the joint solve of a bending road converges linearly (decrease ratios
  // 0.5–0.6 per iteration on the curved benchmark flights, 17 iterations), and its χ² stays
  // far above the threshold from the first iterations (14–57 per dof against 3). χ² and the
  // other sums then cover the segments tested, the last one where its solve stopped.
  double decide_above_chi2_per_dof = 0.0;
};

struct NormalConsistency {
  bool valid = false;          // at least one segment had enough keyframes to be tested
  int num_segments = 0;        // tested segments
  int num_keyframes = 0;       // keyframes with a normal term in them
  int num_reprojection_residuals = 0;
  // The whitening, keyframe-weighted mean over the segments: pixel σ of the reprojection
  // residuals, the normals' white σ (floored at kMinNormalSigmaRad) and before the floor.
  double sigma_px = 0.0;
  double sigma_normal_deg = 0.0;
  double measured_sigma_normal_deg = 0.0;
  double chi2 = 0.0;
  int dof = 0;
  double chi2_per_dof = 0.0;
  double reprojection_increase = 0.0;  // first term of χ² (whitened)
  double normal_remaining = 0.0;       // second term of χ²
  int image_only_iterations = 0;
  int joint_iterations = 0;
  // NormalConsistencyOptions::decide_above_chi2_per_dof: the test stopped once χ² / dof was
  // sure to exceed it (χ² is then at least that of the segments' optima, not equal to it),
  // before `num_segments` reached `segments_in_map`.
  bool decided_early = false;
  int segments_in_map = 0;
  double time_s = 0.0;
};

// Runs the test on the keyframes of `map` and their observations (the map is not modified:
// the solves work on copies of the poses and points). The observations are taken as they
// are: run it on a map whose outliers a BA removed.
NormalConsistency TestNormalConsistency(const SparseMap& map,
                                        const NormalConsistencyOptions& options);

void to_json(nlohmann::ordered_json& j, const NormalConsistency& result);

namespace internal {

// The least cost a solve at `cost` can still reach, given its successive cost decreases
// (oldest first): near its optimum the joint solve converges linearly, each decrease a ratio
// q of the one before, so what is left after a decrease d is about d q / (1 − q). Returned:
// `cost` less ten times that, with q the larger of the last two ratios; −infinity while the
// decreases do not shrink yet (fewer than three, or q >= 0.9), when nothing can be said.
double LeastReachableCost(const std::vector<double>& decreases, double cost);

}  // namespace internal

}  // namespace pavemap
