#pragma once

// Stereo matching of the left image's features along the rectified row: descriptor distance
// against the right image's features, the dense disparity (when given) as a prior that
// narrows the search, and a subpixel refinement by patch correlation at the feature's pyramid
// level (zero-mean NCC; the peak fitted as a Gaussian or a parabola, with its pull toward whole
// pixels cancelled by a half-pixel-shifted second fit). The result gives every matched
// feature its right-image u, hence its depth.

#include <nlohmann/json_fwd.hpp>
#include <opencv2/core/mat.hpp>
#include <string>
#include <vector>

#include "core/stereo_rig.h"
#include "features/orb_extractor.h"

namespace pavemap {

struct StereoMatchOptions {
  // Largest Hamming distance for a left/right descriptor match (of 256 bits).
  int max_descriptor_distance = 70;
  // Vertical tolerance of a match at level 0, pixels (multiplied by the level's scale).
  double row_tolerance_px = 2.0;
  // Depth range searched without a prior: the disparity lies in [fx b / max, fx b / min].
  double min_depth_m = 0.8;
  double max_depth_m = 60.0;
  // With a valid dense disparity d at the feature, search only u_left - d ± this, pixels.
  double prior_window_px = 2.0;
  // When no right feature matches but the prior is valid, take the prior and refine it by
  // correlation (the right image often lacks the corner the left one has).
  bool use_prior_without_match = true;
  // Correlation window half-size and the ± search around the descriptor match, in pixels of
  // the feature's level.
  int refine_half_window = 5;
  int refine_search_px = 3;
  // Smallest zero-mean normalised cross-correlation of an accepted match (wrong positions in
  // random texture score about 0.5, true ones above 0.9).
  double min_correlation = 0.8;
  // Average the sub-pixel estimate with the same fit on the right image shifted by half a
  // pixel, whose pull toward whole pixels is mirrored (Shimizu & Okutomi 2003).
  bool cancel_subpixel_bias = true;
  // Fit the sub-pixel peak as a Gaussian (a parabola through the scores' logarithms) instead of
  // a parabola. With the cancellation the per-level mean disparity errors are <= 0.009 px on
  // the benchmark flights (parabola alone: up to 0.041 px, i.e. 1.3 % of a 3 px disparity,
  // a depth bias by pyramid level that the trajectory's scale follows; results/subpixel_bias.md).
  bool gaussian_subpixel_fit = true;
  // Replace the peak fit by a direct alignment: Gauss-Newton on the shift, gain and offset
  // that best map the right patch, sampled by quintic spline along its rows, onto the left
  // one, started from the fit. A peak fit's error depends on the patch's texture, so it is
  // the same in every frame that sees a landmark (about half the error variance on the
  // benchmark flights, results/vo_keyframes.md) and does not average out over them; the
  // alignment's error is mostly the images' noise (common share 0.01-0.02). End to end it is
  // mixed (8 of 12 benchmark stretches better, the 60 s flights' ATE 4.9 % worse on average;
  // results/vo_keyframes.md) for ~4 ms CPU per frame, so it is off by default.
  bool direct_subpixel_alignment = false;
  // Gaussian sigma (pixels of the level) of the smoothing both images get for the alignment:
  // 0.7 removes the mean bias the unsmoothed alignment has on some textures (+0.08 % of the
  // disparity at 7 m), the value the measurements of results/vo_keyframes.md used.
  double direct_alignment_blur_px = 0.7;

  void Check() const;
};

nlohmann::ordered_json StereoMatchOptionsToJson(const StereoMatchOptions& options);
void StereoMatchOptionsFromJson(const nlohmann::json& json, const std::string& context,
                                StereoMatchOptions* options);

struct StereoMatchStats {
  int descriptor_matches = 0;
  int prior_matches = 0;
  int rejected_by_refinement = 0;
  int accepted = 0;
};

// Fills (*u_right)[i] for every left keypoint i: the subpixel right-image u, or -1 when
// unmatched. `disparity_prior` is empty or CV_32FC1 at the left image's size (<= 0 invalid).
StereoMatchStats MatchStereo(const FeatureSet& left, const FeatureSet& right,
                             const cv::Mat& disparity_prior, const StereoRig& rig,
                             const StereoMatchOptions& options, std::vector<float>* u_right);

}  // namespace pavemap
