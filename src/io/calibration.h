#pragma once

#include <Eigen/Core>
#include <opencv2/core/mat.hpp>
#include <string>

#include "core/stereo_rig.h"

namespace pavemap {

// The camera calibration of a flight, as read from calibration.json (or another layout's
// files), reduced to the rectified StereoRig every algorithm uses. For raw (unrectified)
// input, the rectification maps turn raw images into images of that rig.
struct Calibration {
  StereoRig rig;  // the rectified rig
  bool needs_rectification = false;
  // Valid when needs_rectification: remap tables for cv::remap (CV_16SC2 + CV_16UC1).
  cv::Mat left_map1, left_map2, right_map1, right_map2;
  // Rotation from the raw left-camera frame to the rectified one (identity for rectified
  // input): point_in_rectified = rectified_from_raw_left * point_in_raw_left.
  Eigen::Matrix3d rectified_from_raw_left = Eigen::Matrix3d::Identity();
  std::string source;  // file it came from, for messages
};

// Reads calibration.json: model "pinhole" (rectified: fx, fy, cx, cy, baseline_m) or
// "pinhole_radtan" (raw K and distortion of both cameras plus right_from_left, rectified here
// with cv::stereoRectify). Missing, extra or mistyped fields are InputErrors naming the field.
// pinhole_radtan fields (row-major arrays): left_K[9], left_distortion[4|5] (k1 k2 p1 p2
// [k3]), right_K[9], right_distortion[4|5], right_from_left_rotation[9],
// right_from_left_translation_m[3]; gps_lever_arm_m is given in the raw left-camera frame
// and reported in the rectified one.
Calibration ReadCalibrationJson(const std::string& path);

// Builds the rectified rig and remap tables for a raw stereo pair. k_* are 3x3 intrinsics,
// dist_* radtan coefficients (k1 k2 p1 p2 [k3]); x_right = R * x_left + t. The rectified
// images keep the raw size and are cropped to valid pixels (alpha = 0). Throws InputError
// naming `source` when the pair cannot be rectified horizontally (baseline not along x).
Calibration RectifyStereoPair(const cv::Mat& k_left, const cv::Mat& dist_left,
                              const cv::Mat& k_right, const cv::Mat& dist_right,
                              const cv::Mat& right_from_left_rotation,
                              const cv::Mat& right_from_left_translation, int width, int height,
                              const std::string& source);

// Writes a rectified pinhole calibration.json (atomic).
void WriteCalibrationJson(const std::string& path, const StereoRig& rig);

}  // namespace pavemap
