#pragma once

// The per-frame ground plane: the measurement n_k (normal in the camera frame) that the
// normal factor of the VO and BA uses.
//
// Convention: the plane is {X in the left-camera frame : n . X + d = 0} with n a unit vector
// pointing from the road toward the camera and d > 0 the camera's distance to the plane.
// SignedDistance(X) = n . X + d is the height of X above the road (potholes are negative).

#include <Eigen/Core>
#include <opencv2/core/mat.hpp>
#include <string>
#include <vector>

#include "core/stereo_rig.h"
#include "stereo/stereo_options.h"

namespace pavemap {

struct GroundPlane {
  Eigen::Vector3d normal_in_cam = Eigen::Vector3d(0, 0, -1);  // unit, toward the camera
  double distance_m = 0.0;                                     // d > 0
  // The same plane as disparity = a*u + b*v + c over left pixels (u, v) of the rig it was
  // fitted with (exact for a rectified pair).
  Eigen::Vector3d disparity_coefficients = Eigen::Vector3d::Zero();
  double inlier_ratio = 0.0;  // inliers / samples
  double rms_m = 0.0;         // RMS point-to-plane distance of the inliers (metres)
  double rms_px = 0.0;        // RMS disparity residual of the inliers (pixels of the fit)
  double valid_ratio = 0.0;   // valid disparity pixels / image pixels
  int num_samples = 0;
  int num_inliers = 0;
  bool valid = false;
  // Which first estimate the plane came from (StereoMatcher::ComputeGroundPlane: kSgbm also
  // when the sparse seed failed and the dense one decided the frame).
  PlaneSeed seed = PlaneSeed::kSgbm;
  // Why the plane is not valid (empty when valid).
  std::string invalid_reason;

  double SignedDistance(const Eigen::Vector3d& point_in_cam) const {
    return normal_in_cam.dot(point_in_cam) + distance_m;
  }
};

// A sample for the plane fit: left pixel and its disparity.
struct DisparitySample {
  float u = 0.0f;
  float v = 0.0f;
  float disparity = 0.0f;
};

// The metric plane of disparity = a*u + b*v + c seen by `rig`. Returns false when the
// coefficients do not describe a plane in front of the camera.
bool PlaneFromDisparityCoefficients(const Eigen::Vector3d& coefficients, const StereoRig& rig,
                                    Eigen::Vector3d* normal_in_cam, double* distance_m);
// The inverse: disparity coefficients of a metric plane (n . X + d = 0, d > 0).
Eigen::Vector3d DisparityCoefficientsFromPlane(const Eigen::Vector3d& normal_in_cam,
                                               double distance_m, const StereoRig& rig);

// Samples every `stride`-th pixel of a CV_32F disparity map (invalid <= 0).
std::vector<DisparitySample> SampleDisparity(const cv::Mat& disparity, int stride);

// RANSAC (3-point minimal sets, deterministic for options.ransac_seed) followed by
// least-squares refinement (SVD) on the inliers, in the space chosen by options.plane_space.
// `valid_ratio` is copied into the result and checked against options.min_valid_ratio. The
// thresholds ransac_threshold (disparity pixels) and max_rms_px refer to the pixels of `rig`.
GroundPlane FitGroundPlane(const std::vector<DisparitySample>& samples, const StereoRig& rig,
                           const StereoOptions& options, double valid_ratio = 1.0);

// Plane through 3-D points (RANSAC with a threshold of options.ransac_threshold metres, then
// total least squares by SVD); the normal is oriented toward the origin (the camera).
// Validity uses the inlier ratio only.
GroundPlane FitGroundPlaneToPoints(const std::vector<Eigen::Vector3d>& points_in_cam,
                                   const StereoOptions& options);

// Refines `plane` (fitted with `rig`, whose size must match the images) by direct photometric
// alignment: Gauss-Newton on the plane's disparity coefficients plus a gain and bias between
// the cameras, minimising sum |gain*I_r(u - disp(u,v), v) + bias - I_l(u,v)|^2 (Huber) over
// textured pixels whose SGBM disparity `disparity_hint` (any resolution, scaled by
// `hint_scale` to the pixels of `rig`) agrees with the plane within options.ransac_threshold
// pixels of `rig`. Keeps the plane when the
// alignment does not converge. Returns true when the plane was updated.
bool RefinePlanePhotometric(const cv::Mat& left_gray, const cv::Mat& right_gray,
                            const cv::Mat& disparity_hint, int hint_scale, const StereoRig& rig,
                            const StereoOptions& options, GroundPlane* plane);

// Sparse row-search stereo for seeding the plane: on a grid of `stride` pixels (first point at
// stride/2), textured left windows of (2*radius+1)^2 pixels matched along the same row of the
// right image by ZNCC over the integer disparities [min_disparity, min_disparity +
// num_disparities), with a parabola through the best score and its neighbours. A point is kept
// when its best score is >= min_score, lies inside the range (not at an end) and beats every
// candidate beyond its neighbours by a margin. `num_grid_points` (optional) receives the number
// of grid points tried, for the valid ratio.
std::vector<DisparitySample> SparseRowMatches(const cv::Mat& left_gray,
                                              const cv::Mat& right_gray, int min_disparity,
                                              int num_disparities, int stride, int radius,
                                              double min_score, int* num_grid_points = nullptr);

// RefinePlanePhotometric seeded by sparse samples on a grid of `stride` pixels (from
// SparseRowMatches): it aligns the pixels of the grid cells whose sample agrees with the plane
// within options.ransac_threshold (pixels of `rig`) instead of those whose dense disparity does.
bool RefinePlanePhotometricSparse(const cv::Mat& left_gray, const cv::Mat& right_gray,
                                  const std::vector<DisparitySample>& samples, int stride,
                                  const StereoRig& rig, const StereoOptions& options,
                                  GroundPlane* plane);

// The rig of images resized by 1/factor with cv::INTER_AREA (pixel centres move accordingly).
StereoRig DownsampleRig(const StereoRig& rig, int factor);

}  // namespace pavemap
