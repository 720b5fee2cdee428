#pragma once

// Every option of the stereo VO (JSON section "vo" of the pipeline configuration).

#include <nlohmann/json_fwd.hpp>

#include <string>

#include "features/orb_extractor.h"
#include "ba/normal_weight.h"
#include "features/stereo_matcher.h"

namespace pavemap {

struct VoOptions {
  FeatureOptions features;
  StereoMatchOptions stereo;

  // --- Normal factor (paper Eq. 7–8) ---
  // λ: weight of the ground-normal residual against the reprojection residuals. 0 is the
  // plain stereo VO. About 1 / σ_n² for a frame normal good to σ_n ≈ 0.5° (10000, with
  // kAuto below: the paper's VO). Off (0) by default: the VO would commit to one n_w from
  // its first Δ keyframes before anything can tell whether the road is one plane, and on
  // the curved benchmark roads that cost 6–83 % of ATE after the full BA
  // (results/accuracy.md, "paper" method); the full BA applies the factor where its
  // consistency test finds the normals agree with the images (BaOptions::normal_test), and
  // on the planar flights that was as good or better than the factor in both stages
  // (results/normal_test.md). The frame normals are measured and kept in the map either way.
  double normal_weight = 0.0;
  // Huber scale of the normal residual (its norm is about the angle in radians).
  double normal_huber = 0.035;
  // Δ: n_w is optimised with the first this many keyframes that carry a valid normal, then
  // held constant.
  int normal_window_keyframes = 10;
  // kAuto: once n_w is held, λ = 1 / (τ σ²) re-estimated after every local BA from the
  // residuals of the last normal_noise_keyframes keyframes against n_w (ba/normal_weight.h):
  // a road that bends away from n_w raises σ and τ and so lowers λ, a planar road keeps it
  // near 1 / σ_n². normal_weight is λ until then. kFixed: λ = normal_weight throughout.
  NormalWeightMode normal_weight_mode = NormalWeightMode::kAuto;
  int normal_noise_keyframes = 50;

  // --- Tracking ---
  // χ² rejection thresholds (95 %, 1-px sigma) for stereo (3 dof) and mono (2 dof).
  double chi2_stereo = 7.815;
  double chi2_mono = 5.991;
  // The stereo residual of tracking and local BA: 0 for (u_l, v, u_r) (ORB-SLAM2's), w > 0 for
  // (u_l, v, w (u_l - u_r)), whose disparity is weighted by its own accuracy (w = sigma of the
  // corner position / sigma of the disparity; ba/cost_functions.h StereoResidual,
  // results/vo_keyframes.md). The BA has the same option (ba.stereo_disparity_weight).
  double stereo_disparity_weight = 0.0;
  // Align every tracked feature to its landmark's template, the patch around the landmark's
  // first observation (cv::calcOpticalFlowPyrLK at the template's pyramid level, from the
  // matched corner). A FAST corner lies on a whole pixel of its level: each observation of a
  // landmark is off by its own quantisation, σ ≈ 0.29 px per axis at the level, which the
  // pose and the BA see as noise. The aligned observations all measure the template's centre:
  // over twelve 30 s benchmark stretches the VO + BA keyframes' error fell from 0.88 / 0.86 cm
  // (vertical / horizontal means) to 0.26 / 0.48 cm, lower on 11 of 12, for about 3.6 ms more
  // tracking CPU per frame (results/vo_alignment.md).
  bool align_tracked_features = true;
  // Half-size of the alignment window, level pixels (5: the stereo correlation's 11 x 11).
  int alignment_half_window_px = 5;
  // Give each template the gain and offset of the image around the matched corner before the
  // alignment, whose optical flow assumes constant brightness. Without it, auto-exposure and
  // vignetting pull the aligned positions systematically (the same stretches: 2.14 / 1.00 cm,
  // worse than the corners on 8 of 12).
  bool alignment_normalize_gain = true;
  // Pose-only optimisation: rounds of (solve, χ² test) and iterations per round.
  int pose_rounds = 4;
  int pose_iterations = 10;
  // Projection search radius around the predicted position, level-0 pixels (× level scale).
  double search_radius_px = 10.0;
  // Wider radius used after PnP or when the motion model is not trusted.
  double wide_search_radius_px = 25.0;
  // Largest Hamming distance of a landmark/feature match, and the best/second-best ratio.
  int max_match_distance = 80;
  double match_ratio = 0.9;
  // Below this many projection matches the prediction is not trusted and PnP RANSAC runs.
  int min_matches_without_pnp = 40;
  // PnP RANSAC (EPnP) reprojection threshold in pixels and iterations.
  double pnp_reprojection_px = 3.0;
  int pnp_iterations = 200;
  // A frame is tracked when at least this many observations pass the χ² test.
  int min_tracking_inliers = 25;
  // Stereo points needed to (re-)initialise a map from one frame.
  int min_init_stereo_points = 60;
  // After a loss, frames to wait before re-initialising from stereo (tracking against the
  // old map with the motion-model bridge is tried first).
  int reinit_after_lost_frames = 2;
  // Keyframes whose landmarks make up the local map tracked against.
  int local_map_keyframes = 8;

  // --- Keyframes ---
  // A new keyframe when the tracked landmarks fall below this share of the reference
  // keyframe's, or after this many frames / metres / degrees since the last keyframe.
  double keyframe_tracked_ratio = 0.75;
  int keyframe_max_frames = 15;
  double keyframe_max_distance_m = 0.5;
  double keyframe_max_rotation_deg = 10.0;
  // ... or when fewer landmarks than this are tracked.
  int keyframe_min_tracked = 120;
  // New landmarks only from stereo points closer than this (their depth is known).
  double max_new_landmark_depth_m = 30.0;

  // --- Local mapping ---
  // Keyframes optimised jointly (the newest plus its best covisible ones); keyframes outside
  // the window that see the window's landmarks are held fixed (at most max_fixed_keyframes).
  int local_window_keyframes = 6;
  int max_fixed_keyframes = 10;
  // Two keyframes are covisible when they share at least this many landmarks.
  int min_covisible_landmarks = 15;
  // Solver iterations of the two local-BA passes (before / after removing χ² outliers).
  int local_ba_iterations = 8;
  // Landmark culling: drop a landmark found in less than this share of the frames that
  // should have seen it, or seen by a single keyframe after two more were made.
  double cull_min_found_ratio = 0.25;

  // Keep every tracked frame's inlier observations in the map (the full BA re-estimates
  // non-keyframe poses from them); keyframe observations are always kept.
  bool record_frame_observations = true;

  // Throws std::invalid_argument naming the field.
  void Check() const;
};

nlohmann::ordered_json VoOptionsToJson(const VoOptions& options);
// `context` names the source for messages, e.g. "config.json: section 'vo'".
void VoOptionsFromJson(const nlohmann::json& json, const std::string& context, VoOptions* options);

}  // namespace pavemap
