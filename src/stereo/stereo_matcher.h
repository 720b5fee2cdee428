#pragma once

// Dense stereo of one rectified frame: SGBM disparity, confidence, depth, 3-D points, the
// per-pixel normal map and the frame's ground plane (n_k). One StereoMatcher serves a whole
// flight; Compute is const and safe to call from several threads at once.

#include <opencv2/core/mat.hpp>
#include <string>

#include "core/stereo_rig.h"
#include "stereo/ground_plane.h"
#include "stereo/stereo_options.h"

namespace pavemap {

// What Compute produces besides disparity and confidence.
struct StereoOutputs {
  bool depth = false;
  bool points = false;
  bool normals = false;
  // Normals from the disparity averaged over this many pixels square (1 = full resolution),
  // see NormalMapFromDisparity.
  int normals_downsample = 1;
  bool plane = true;
};

struct FrameStereo {
  // False when the pair could not be matched at all (empty, wrong size or type); `failure`
  // says why and plane.valid is false. Never an exception for a bad frame.
  bool ok = false;
  std::string failure;
  cv::Mat disparity;   // CV_32F, left-image pixels; <= 0 invalid
  cv::Mat confidence;  // CV_32F in [0, 1]; 0 where the disparity is invalid
  cv::Mat depth;       // CV_32F metres along the optical axis; 0 invalid
  cv::Mat points;      // CV_32FC3, left-camera frame (metres); (0, 0, 0) invalid
  cv::Mat normals;     // CV_32FC3, unit, pointing toward the camera; (0, 0, 0) invalid
  GroundPlane plane;   // fitted on the full-resolution disparity (when requested)
  double valid_ratio = 0.0;  // valid disparity pixels / pixels
};

class StereoMatcher {
 public:
  // Throws std::invalid_argument when the rig or the options are invalid.
  StereoMatcher(const StereoRig& rig, const StereoOptions& options);

  const StereoRig& rig() const { return rig_; }
  const StereoOptions& options() const { return options_; }
  // The disparity search range in use (full resolution).
  int min_disparity() const { return min_disparity_; }
  int num_disparities() const { return num_disparities_; }

  // Full-resolution dense stereo. Images: 8-bit gray or BGR, the rig's size.
  FrameStereo Compute(const cv::Mat& left, const cv::Mat& right,
                      const StereoOutputs& outputs = StereoOutputs()) const;

  // Fast per-frame ground normal. Default (options.plane_seed kSparse): sparse row-search
  // stereo on a grid (SparseRowMatches), RANSAC + least-squares plane in disparity space, then
  // direct photometric refinement of the full-resolution pair; no dense matching. A frame whose
  // sparse fit is invalid or whose photometric step is rejected falls back to the dense seed:
  // SGBM on the pair downsampled by options.plane_downsample, RANSAC + least squares, then
  // (options.plane_photometric_refinement) the photometric refinement. plane.seed says which
  // decided. A frame that cannot be matched gets valid = false.
  GroundPlane ComputeGroundPlane(const cv::Mat& left, const cv::Mat& right) const;

  // SGBM disparity (CV_32F, <= 0 invalid) of a gray pair of any size, with the search range
  // divided by `downsample` (the pair is assumed already resized by that factor).
  cv::Mat ComputeDisparity(const cv::Mat& left_gray, const cv::Mat& right_gray,
                           int downsample = 1) const;

  // Empty when the pair can be matched, else why not (empty, size, type).
  std::string CheckPair(const cv::Mat& left, const cv::Mat& right) const;

 private:
  // ComputeDisparity with this many sub-pixel refinement iterations.
  cv::Mat ComputeDisparityRefined(const cv::Mat& left_gray, const cv::Mat& right_gray,
                                  int downsample, int subpixel_iterations) const;

  // Empty when the pair is usable, else the reason; fills gray copies.
  std::string PreparePair(const cv::Mat& left, const cv::Mat& right, cv::Mat* left_gray,
                          cv::Mat* right_gray) const;

  StereoRig rig_;
  StereoOptions options_;
  int min_disparity_ = 0;
  int num_disparities_ = 16;
};

// Refines a disparity map (CV_32F, <= 0 invalid) of a gray pair in place: per pixel, Gauss-
// Newton on sum_w (I_r(u - d, v) + offset - I_l(u, v))^2 over a (2*radius+1)^2 window.
// Steps are limited to 0.5 px each and 1 px in total; textureless windows keep their value.
void RefineDisparitySubpixel(const cv::Mat& left_gray, const cv::Mat& right_gray, int radius,
                             int iterations, cv::Mat* disparity);

// Per-pixel confidence in [0, 1] from the local valid fraction and disparity spread over a
// (2*radius+1)^2 window: valid_fraction * exp(-variance / (2 sigma^2)).
cv::Mat DisparityConfidence(const cv::Mat& disparity, int radius, double sigma_px);

// Depth (CV_32F, 0 invalid) and points (CV_32FC3, zero invalid) of a disparity map.
cv::Mat DepthFromDisparity(const cv::Mat& disparity, const StereoRig& rig);
cv::Mat PointsFromDisparity(const cv::Mat& disparity, const StereoRig& rig);

// Normal map (CV_32FC3, unit, toward the camera, zero invalid) by a local least-squares plane
// disparity = a*u + b*v + c over a (2*radius+1)^2 window, computed with box filters (integral
// sums) so the cost does not depend on the window size. Fitting in disparity space keeps the
// noise homoscedastic; the fitted plane maps exactly to a metric normal.
cv::Mat NormalMapFromDisparity(const cv::Mat& disparity, const StereoRig& rig, int radius,
                               double min_valid_fraction);
// The same normals from the disparity averaged over `downsample`^2 blocks (a block needs half
// its pixels valid), with the window scaled to the same width in full-resolution pixels, and
// each valid pixel given its block's normal: the window (31 px by default) is far wider than a
// block, so the normals barely change while the cost drops by downsample^2. downsample 1 is
// the function above.
cv::Mat NormalMapFromDisparity(const cv::Mat& disparity, const StereoRig& rig, int radius,
                               double min_valid_fraction, int downsample);

// Fraction of pixels with disparity > 0.
double ValidRatio(const cv::Mat& disparity);

}  // namespace pavemap
