#pragma once

// Motion stereo: the depth of a keyframe from its own left image and the left image of
// another keyframe of the same flight. Consecutive keyframes of a road flight are 0.3-1 m
// apart with millimetre relative poses after the BA, a baseline 6-20x the rig's 5 cm, and the
// depth error sigma_z = z^2 sigma_d / (f B) falls by the same factor. The pair is rectified
// with cv::stereoRectify (the camera moves mostly along the image's v axis, so the rectified
// pair is usually vertical and is turned to horizontal epipolar lines for SGBM), matched by
// the rig's StereoMatcher (SGBM + sub-pixel refinement), and the rectified disparity is
// sampled back on the keyframe's own pixel grid through the homography P1 R1 K^-1 (the
// rectified camera differs from the keyframe's by a rotation only). Finally it is combined
// with the rig's depth pixel by pixel (docs/mapping.md, "Motion stereo").
//
//   int j = ChooseMotionStereoPartner(world_from_cams, k, median_depth, options);
//   MotionStereoDepth m = ComputeMotionStereo(gray_k, gray_j, cam_j_from_cam_k, rig, ...);
//   CombinedDepth d = CombineRigAndMotionDepth(rig_depth, rig_conf, rig_scale, m, options);

#include <nlohmann/json_fwd.hpp>
#include <opencv2/core/mat.hpp>
#include <string>
#include <vector>

#include "core/rigid3d.h"
#include "core/stereo_rig.h"
#include "stereo/stereo_options.h"

namespace pavemap {

// What a pixel gets where the rig's and the motion-stereo depth disagree (beyond
// agreement_sigmas of their combined sigma).
enum class DepthConflictPolicy {
  kDrop,    // neither: one of them is a mismatch and we cannot tell which
  kRig,     // the rig's (it sees moving objects correctly; motion stereo does not)
  kMotion,  // the motion-stereo depth
};
const char* ToString(DepthConflictPolicy policy);
// Throws InputError naming `context` for an unknown name.
DepthConflictPolicy ParseDepthConflictPolicy(const std::string& name, const std::string& context);

struct MotionStereoOptions {
  // Compute motion stereo at keyframes (config section "motion_stereo").
  bool enabled = true;
  // Partner keyframe: the one whose camera centre is closest to target_baseline_ratio * z
  // away (z = the keyframe's median rig depth), within [min_baseline_ratio,
  // max_baseline_ratio] * z. With B proportional to z the disparity is f * ratio pixels at
  // every altitude (64 px for f = 425, ratio 0.15) and the along-track overlap is
  // 1 - ratio / (image_height / fy) (86 % with the benchmark rig's 1.06 z along-track
  // footprint).
  double target_baseline_ratio = 0.15;
  double min_baseline_ratio = 0.05;
  double max_baseline_ratio = 0.3;
  // Keyframes searched on each side (later keyframes first; earlier ones only when no later
  // one fits, so that no image pair is matched twice).
  int max_partner_offset = 10;
  // Largest share of the baseline along the optical axis (|T_z| / |T|): forward motion puts
  // the epipole inside the image, where rectification degenerates.
  double max_axial_fraction = 0.5;
  // Motion stereo only where the rig's per-pixel depth sigma at the keyframe's median depth
  // is at least this (metres); 0 = always. A 3 cm pothole needs a fused height noise of
  // <= 0.6 cm (mean depth >= 3.5 sigma, docs/mapping.md), and fusing the keyframes divides the
  // per-pixel sigma by only ~6-10 (the rig's 7.4 cm at 2.5 m fused to 0.5-1 cm,
  // results/mapping.md), so the rig alone is enough below ~4 cm per pixel, i.e. below
  // z = sqrt(0.04 f b / sigma_d) = 1.8 m for the benchmark rig: above it motion stereo runs.
  double min_rig_sigma_m = 0.04;
  // Disparity search range: the [depth_quantile, 1 - depth_quantile] quantiles of the rig's
  // depth (averaged over 17 x 17 pixels, so its noise does not widen them), widened by
  // depth_margin on each side (fraction of the depth).
  double depth_quantile = 0.01;
  double depth_margin = 0.1;
  // Match at 1/downsample of the resolution (1 or 2; 2 costs about 1/6 of the CPU, the
  // disparity error in full-resolution pixels doubles).
  int downsample = 1;
  // Disparity error (pixels of the matched pair) behind the motion-stereo depth sigma
  // sigma_z = z^2 disparity_sigma_px / (f B).
  double disparity_sigma_px = 0.25;
  // Motion-stereo pixels whose matcher confidence (valid fraction x exp(-var / 2 sigma^2) of
  // the disparity over 5 x 5 px) is below this are dropped. The rig cannot veto them at 5-7 m
  // (its 3 sigma is over 1 m there), and a few mismatched views of the rim or of grass became
  // 5-20 cm deep false damage candidates.
  double min_confidence = 0.5;
  // Rig and motion depth agree when |z_rig - z_motion| <= agreement_sigmas * sqrt(s_rig^2 +
  // s_motion^2); then the pixel gets their inverse-variance mean.
  double agreement_sigmas = 3.0;
  DepthConflictPolicy conflict = DepthConflictPolicy::kDrop;
  // Keep the rig depth where motion stereo has none (outside the overlap, occlusions). Off:
  // every ground point passes through the overlap of some keyframe pair, and mixing the rig's
  // sigma (36 cm at 5.5 m) into cells with few precise views made 33 of 40 false damage
  // candidates on the first 30 s of the 5.5 m flight (RMS 1.07 -> 0.18 cm without them,
  // completeness unchanged; results/mapping_motion_stereo.md).
  bool keep_rig_only = false;

  // Throws std::invalid_argument naming the field.
  void Check() const;
};

nlohmann::ordered_json MotionStereoOptionsToJson(const MotionStereoOptions& options);
// Unknown keys are InputErrors naming `context` and the key.
void MotionStereoOptionsFromJson(const nlohmann::json& json, const std::string& context,
                                 MotionStereoOptions* options);

// The partner of keyframe k among world_from_cams (the keyframes' poses in flight order) for
// a scene at depth depth_m, or -1 when none fits.
int ChooseMotionStereoPartner(const std::vector<Rigid3d>& world_from_cams, int k, double depth_m,
                              const MotionStereoOptions& options);

// Quantiles q and 1 - q and the median of a CV_32F depth map (<= 0 or non-finite invalid)
// averaged over 17 x 17 pixels (pixels with at least half of the window valid, on a 4-pixel
// grid); false when fewer than 100 such pixels exist.
bool DepthQuantiles(const cv::Mat& depth, double q, double* low, double* median, double* high);

struct MotionStereoDepth {
  bool ok = false;
  std::string failure;   // why not, when !ok
  cv::Mat depth_m;       // CV_32F, the keyframe's pixel grid, z along its optical axis; 0 invalid
  cv::Mat depth_sigma_m; // CV_32F, 0 where invalid
  cv::Mat confidence;    // CV_32F in [0, 1] (the matcher's, sampled back)
  double baseline_m = 0.0;
  bool vertical = false;  // the rectified pair had vertical epipolar lines
  int min_disparity = 0;  // search range of the matched (possibly downsampled) pair
  int num_disparities = 0;
  double valid_ratio = 0.0;  // valid pixels of depth_m / pixels
};

// Depth of the camera of `image` (8-bit gray, the rig's size) from it and `partner_image` (the
// same camera at partner_from_cam: p_partner = partner_from_cam * p_cam) for scene depths in
// [min_depth_m, max_depth_m]. `matcher_options`: SGBM and sub-pixel settings (its search range
// is replaced). Never throws for a bad pair: ok = false with the reason.
MotionStereoDepth ComputeMotionStereo(const cv::Mat& image, const cv::Mat& partner_image,
                                      const Rigid3d& partner_from_cam, const StereoRig& rig,
                                      double min_depth_m, double max_depth_m,
                                      const MotionStereoOptions& options,
                                      const StereoOptions& matcher_options);

struct DepthCombineStats {
  long agree = 0;        // both depths, within agreement: inverse-variance mean
  long conflict = 0;     // both, disagreeing: options.conflict
  long motion_only = 0;  // only motion stereo
  long rig_only = 0;     // only the rig (kept when keep_rig_only)
};

struct CombinedDepth {
  cv::Mat depth_m;        // CV_32F, 0 invalid
  cv::Mat depth_sigma_m;  // CV_32F
  cv::Mat confidence;     // CV_32F
  DepthCombineStats stats;
};

// Per pixel: rig depth rig_depth (CV_32F, <= 0 invalid) with sigma rig_sigma_scale * z^2 and
// confidence rig_confidence (CV_32F or empty = 1), and the motion-stereo depth.
CombinedDepth CombineRigAndMotionDepth(const cv::Mat& rig_depth, const cv::Mat& rig_confidence,
                                       double rig_sigma_scale, const MotionStereoDepth& motion,
                                       const MotionStereoOptions& options);

}  // namespace pavemap
