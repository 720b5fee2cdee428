#pragma once

#include <Eigen/Core>
#include <string>

namespace pavemap {

// A rectified pinhole stereo pair: both cameras share fx, fy, cx, cy; the right camera sits at
// +baseline_m along the left camera's x axis (OpenCV frame: x right, y down, z forward).
// Passed by const reference to every algorithm that needs it (no global camera state).
struct StereoRig {
  int width = 824;
  int height = 449;
  double fx = 425.0;
  double fy = 425.0;
  double cx = 411.5;
  double cy = 224.0;
  double baseline_m = 0.05;
  // GPS antenna position in the left-camera frame (metres).
  Eigen::Vector3d gps_lever_arm_m = Eigen::Vector3d::Zero();

  // Throws std::invalid_argument naming the field when a value is out of range.
  void Check() const;

  // Disparity (pixels) of a point at the given depth, and back.
  double DisparityFromDepth(double depth_m) const { return fx * baseline_m / depth_m; }
  double DepthFromDisparity(double disparity_px) const { return fx * baseline_m / disparity_px; }

  // Left-image pixel (u, v) and right-image u of a point in the left-camera frame.
  Eigen::Vector3d ProjectStereo(const Eigen::Vector3d& point_in_cam) const;
  // The point in the left-camera frame seen at left pixel (u, v) with the given disparity.
  Eigen::Vector3d Backproject(double u, double v, double disparity_px) const;
};

}  // namespace pavemap
