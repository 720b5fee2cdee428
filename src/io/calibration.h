#pragma once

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
  std::string source;  // file it came from, for messages
};

// Reads calibration.json: model "pinhole" (rectified: fx, fy, cx, cy, baseline_m) or
// "pinhole_radtan" (raw K and distortion of both cameras plus right_from_left, rectified here
// with cv::stereoRectify). Missing, extra or mistyped fields are InputErrors naming the field.
Calibration ReadCalibrationJson(const std::string& path);

// Builds the rectified rig and remap tables for a raw stereo pair. k_* are 3x3 intrinsics,
// dist_* radtan coefficients (k1 k2 p1 p2 [k3]); x_right = R * x_left + t.
Calibration RectifyStereoPair(const cv::Mat& k_left, const cv::Mat& dist_left,
                              const cv::Mat& k_right, const cv::Mat& dist_right,
                              const cv::Mat& right_from_left_rotation,
                              const cv::Mat& right_from_left_translation, int width, int height,
                              const std::string& source);

// Writes a rectified pinhole calibration.json (atomic).
void WriteCalibrationJson(const std::string& path, const StereoRig& rig);

}  // namespace pavemap
