#include "io/calibration.h"

#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include "core/error.h"
#include "core/json_fields.h"
#include "io/atomic_write.h"
#include "io/json_file.h"

namespace pavemap {
namespace {

cv::Mat ReadMatrix(JsonObjectReader& reader, const char* key, int rows, int cols) {
  std::vector<double> values;
  reader.Require(key, &values);
  if (static_cast<int>(values.size()) != rows * cols) {
    throw InputError(reader.context() + ": field '" + key + "': expected " +
                     std::to_string(rows * cols) + " numbers, got " +
                     std::to_string(values.size()));
  }
  return cv::Mat(rows, cols, CV_64F, values.data()).clone();
}

cv::Mat ReadDistortion(JsonObjectReader& reader, const char* key) {
  std::vector<double> values;
  reader.Require(key, &values);
  if (values.size() != 4 && values.size() != 5) {
    throw InputError(reader.context() + ": field '" + key +
                     "': expected 4 or 5 radtan coefficients (k1 k2 p1 p2 [k3])");
  }
  return cv::Mat(1, static_cast<int>(values.size()), CV_64F, values.data()).clone();
}

void ReadLeverArm(JsonObjectReader& reader, StereoRig* rig) {
  std::vector<double> lever_arm;
  if (reader.Read("gps_lever_arm_m", &lever_arm)) {
    if (lever_arm.size() != 3) {
      throw InputError(reader.context() + ": field 'gps_lever_arm_m': expected [x, y, z]");
    }
    rig->gps_lever_arm_m = Eigen::Vector3d(lever_arm[0], lever_arm[1], lever_arm[2]);
  }
}

void CheckRig(const StereoRig& rig, const std::string& path) {
  try {
    rig.Check();
  } catch (const std::invalid_argument& error) {
    ThrowInputError(path, error.what());
  }
}

}  // namespace

Calibration ReadCalibrationJson(const std::string& path) {
  const nlohmann::json root = ReadJsonFile(path);
  JsonObjectReader reader(root, path);
  std::string model;
  reader.Require("camera_model", &model);
  Calibration calibration;
  calibration.source = path;
  StereoRig& rig = calibration.rig;
  reader.Require("image_width", &rig.width);
  reader.Require("image_height", &rig.height);
  if (model == "pinhole") {
    reader.Require("fx", &rig.fx);
    reader.Require("fy", &rig.fy);
    reader.Require("cx", &rig.cx);
    reader.Require("cy", &rig.cy);
    reader.Require("baseline_m", &rig.baseline_m);
    ReadLeverArm(reader, &rig);
    reader.Finish();
    CheckRig(rig, path);
    return calibration;
  }
  if (model == "pinhole_radtan") {
    const cv::Mat k_left = ReadMatrix(reader, "left_K", 3, 3);
    const cv::Mat dist_left = ReadDistortion(reader, "left_distortion");
    const cv::Mat k_right = ReadMatrix(reader, "right_K", 3, 3);
    const cv::Mat dist_right = ReadDistortion(reader, "right_distortion");
    const cv::Mat rotation = ReadMatrix(reader, "right_from_left_rotation", 3, 3);
    const cv::Mat translation = ReadMatrix(reader, "right_from_left_translation_m", 3, 1);
    StereoRig raw_size = rig;
    ReadLeverArm(reader, &raw_size);
    reader.Finish();
    if (rig.width <= 0 || rig.height <= 0) {
      ThrowInputError(path, "fields 'image_width'/'image_height': expected positive integers");
    }
    const auto check_focal = [&path](const char* name, const cv::Mat& k) {
      if (!(k.at<double>(0, 0) > 0.0) || !(k.at<double>(1, 1) > 0.0)) {
        ThrowInputError(path, std::string("field '") + name +
                                  "': expected positive focal lengths K[0] and K[4]");
      }
    };
    check_focal("left_K", k_left);
    check_focal("right_K", k_right);
    Calibration rectified = RectifyStereoPair(k_left, dist_left, k_right, dist_right, rotation,
                                              translation, rig.width, rig.height, path);
    // The lever arm is measured on the raw left camera; algorithms work in the rectified one.
    rectified.rig.gps_lever_arm_m = rectified.rectified_from_raw_left * raw_size.gps_lever_arm_m;
    CheckRig(rectified.rig, path);
    return rectified;
  }
  ThrowInputError(path, "field 'camera_model': expected \"pinhole\" or \"pinhole_radtan\", got \"" +
                            model + "\"");
}

Calibration RectifyStereoPair(const cv::Mat& k_left, const cv::Mat& dist_left,
                              const cv::Mat& k_right, const cv::Mat& dist_right,
                              const cv::Mat& right_from_left_rotation,
                              const cv::Mat& right_from_left_translation, int width, int height,
                              const std::string& source) {
  const cv::Size size(width, height);
  cv::Mat r_left, r_right, p_left, p_right, q;
  // alpha = 0: crop to valid pixels only, so no black borders reach the matcher.
  cv::stereoRectify(k_left, dist_left, k_right, dist_right, size, right_from_left_rotation,
                    right_from_left_translation, r_left, r_right, p_left, p_right, q,
                    cv::CALIB_ZERO_DISPARITY, 0.0, size);
  // stereoRectify puts the baseline along x when |t_x| dominates; otherwise the pair is
  // rectified vertically, which no stage of ours handles.
  if (std::abs(p_right.at<double>(1, 3)) > 1e-9 * std::abs(p_right.at<double>(0, 3)) ||
      p_right.at<double>(0, 3) == 0.0) {
    ThrowInputError(source,
                    "right-from-left translation is not mainly along x: expected a "
                    "side-by-side stereo pair (right camera at +x of the left one)");
  }
  Calibration calibration;
  calibration.source = source;
  calibration.needs_rectification = true;
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) calibration.rectified_from_raw_left(r, c) = r_left.at<double>(r, c);
  }
  StereoRig& rig = calibration.rig;
  rig.width = width;
  rig.height = height;
  rig.fx = p_left.at<double>(0, 0);
  rig.fy = p_left.at<double>(1, 1);
  rig.cx = p_left.at<double>(0, 2);
  rig.cy = p_left.at<double>(1, 2);
  // P_right(0,3) = -fx * baseline for a right camera at +baseline along x.
  rig.baseline_m = -p_right.at<double>(0, 3) / p_right.at<double>(0, 0);
  cv::initUndistortRectifyMap(k_left, dist_left, r_left, p_left, size, CV_16SC2,
                              calibration.left_map1, calibration.left_map2);
  cv::initUndistortRectifyMap(k_right, dist_right, r_right, p_right, size, CV_16SC2,
                              calibration.right_map1, calibration.right_map2);
  return calibration;
}

void WriteCalibrationJson(const std::string& path, const StereoRig& rig) {
  nlohmann::ordered_json j;
  j["camera_model"] = "pinhole";
  j["image_width"] = rig.width;
  j["image_height"] = rig.height;
  j["fx"] = rig.fx;
  j["fy"] = rig.fy;
  j["cx"] = rig.cx;
  j["cy"] = rig.cy;
  j["baseline_m"] = rig.baseline_m;
  if (!rig.gps_lever_arm_m.isZero()) {
    j["gps_lever_arm_m"] = {rig.gps_lever_arm_m.x(), rig.gps_lever_arm_m.y(),
                            rig.gps_lever_arm_m.z()};
  }
  WriteFileAtomically(path, j.dump(2) + "\n");
}

}  // namespace pavemap
