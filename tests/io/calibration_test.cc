#include "io/calibration.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <Eigen/LU>
#include <cstdio>
#include <opencv2/calib3d.hpp>
#include <opencv2/core/eigen.hpp>

#include "core/error.h"
#include "io/flight_fixture.h"
#include "io/flight_reader.h"
#include "support/test_support.h"

namespace pavemap {
namespace {

using ::testing::HasSubstr;
using testing::TempDir;
using testing::WriteTextFile;

std::string ErrorOf(const std::string& calibration_json) {
  TempDir dir;
  WriteTextFile(dir.File("calibration.json"), calibration_json);
  try {
    ReadCalibrationJson(dir.File("calibration.json"));
  } catch (const InputError& error) {
    return error.what();
  }
  return "(no error)";
}

const char kGood[] =
    R"({"camera_model": "pinhole", "image_width": 824, "image_height": 449,
        "fx": 425.0, "fy": 425.0, "cx": 411.5, "cy": 224.0, "baseline_m": 0.05})";

TEST(CalibrationTest, ReadsPinhole) {
  TempDir dir;
  WriteTextFile(dir.File("calibration.json"), kGood);
  const Calibration calibration = ReadCalibrationJson(dir.File("calibration.json"));
  EXPECT_FALSE(calibration.needs_rectification);
  EXPECT_EQ(calibration.rig.width, 824);
  EXPECT_EQ(calibration.rig.height, 449);
  EXPECT_DOUBLE_EQ(calibration.rig.fx, 425.0);
  EXPECT_DOUBLE_EQ(calibration.rig.cx, 411.5);
  EXPECT_DOUBLE_EQ(calibration.rig.cy, 224.0);
  EXPECT_DOUBLE_EQ(calibration.rig.baseline_m, 0.05);
  EXPECT_TRUE(calibration.rig.gps_lever_arm_m.isZero());
}

TEST(CalibrationTest, TheShippedD435iCameraFileReads) {
  const Calibration calibration = ReadCalibrationJson("configs/cameras/realsense_d435i.json");
  EXPECT_EQ(calibration.rig.width, 824);
  EXPECT_EQ(calibration.rig.height, 449);
  EXPECT_DOUBLE_EQ(calibration.rig.fx, 425.0);
  EXPECT_DOUBLE_EQ(calibration.rig.fy, 425.0);
  EXPECT_DOUBLE_EQ(calibration.rig.cx, 411.5);
  EXPECT_DOUBLE_EQ(calibration.rig.cy, 224.0);
  EXPECT_DOUBLE_EQ(calibration.rig.baseline_m, 0.05);
}

TEST(CalibrationTest, WriteThenReadRoundTrips) {
  TempDir dir;
  StereoRig rig;
  rig.width = 640;
  rig.height = 400;
  rig.fx = 401.25;
  rig.fy = 402.5;
  rig.cx = 319.75;
  rig.cy = 201.125;
  rig.baseline_m = 0.1194;
  rig.gps_lever_arm_m = Eigen::Vector3d(0.01, -0.2, 0.03);
  WriteCalibrationJson(dir.File("calibration.json"), rig);
  const StereoRig read = ReadCalibrationJson(dir.File("calibration.json")).rig;
  EXPECT_EQ(read.width, 640);
  EXPECT_EQ(read.height, 400);
  EXPECT_DOUBLE_EQ(read.fx, rig.fx);
  EXPECT_DOUBLE_EQ(read.fy, rig.fy);
  EXPECT_DOUBLE_EQ(read.cx, rig.cx);
  EXPECT_DOUBLE_EQ(read.cy, rig.cy);
  EXPECT_DOUBLE_EQ(read.baseline_m, rig.baseline_m);
  EXPECT_TRUE(read.gps_lever_arm_m.isApprox(rig.gps_lever_arm_m));
}

TEST(CalibrationTest, MissingFileNamesIt) {
  EXPECT_THAT(ErrorOf(kGood), HasSubstr("(no error)"));
  try {
    ReadCalibrationJson("/no/such/calibration.json");
    FAIL();
  } catch (const InputError& error) {
    EXPECT_THAT(error.what(), HasSubstr("/no/such/calibration.json: cannot open"));
  }
}

TEST(CalibrationTest, MalformedJson) {
  const std::string error = ErrorOf(R"({"camera_model": "pinhole", "fx": })");
  EXPECT_THAT(error, HasSubstr("calibration.json: malformed JSON"));
}

TEST(CalibrationTest, MissingField) {
  const std::string error = ErrorOf(
      R"({"camera_model": "pinhole", "image_width": 824, "image_height": 449,
          "fy": 425.0, "cx": 411.5, "cy": 224.0, "baseline_m": 0.05})");
  EXPECT_THAT(error, HasSubstr("calibration.json: missing field 'fx'"));
}

TEST(CalibrationTest, ExtraField) {
  const std::string error = ErrorOf(
      R"({"camera_model": "pinhole", "image_width": 824, "image_height": 449, "focal": 1,
          "fx": 425.0, "fy": 425.0, "cx": 411.5, "cy": 224.0, "baseline_m": 0.05})");
  EXPECT_THAT(error, HasSubstr("calibration.json: unknown key 'focal'"));
}

TEST(CalibrationTest, WronglyTypedFields) {
  EXPECT_THAT(ErrorOf(R"({"camera_model": "pinhole", "image_width": 824, "image_height": 449,
                          "fx": "425", "fy": 425.0, "cx": 411.5, "cy": 224.0,
                          "baseline_m": 0.05})"),
              HasSubstr("calibration.json: field 'fx': expected a number"));
  EXPECT_THAT(ErrorOf(R"({"camera_model": "pinhole", "image_width": 824.5, "image_height": 449,
                          "fx": 425, "fy": 425.0, "cx": 411.5, "cy": 224.0,
                          "baseline_m": 0.05})"),
              HasSubstr("field 'image_width': expected an integer"));
  EXPECT_THAT(ErrorOf(R"({"camera_model": 3})"),
              HasSubstr("field 'camera_model': expected a string"));
  EXPECT_THAT(ErrorOf(R"([1, 2])"), HasSubstr("calibration.json: expected a JSON object"));
}

TEST(CalibrationTest, NonPositiveFocalLengthOrBaseline) {
  EXPECT_THAT(ErrorOf(R"({"camera_model": "pinhole", "image_width": 824, "image_height": 449,
                          "fx": 0.0, "fy": 425.0, "cx": 411.5, "cy": 224.0,
                          "baseline_m": 0.05})"),
              HasSubstr("calibration.json: field 'fx': expected a positive number"));
  EXPECT_THAT(ErrorOf(R"({"camera_model": "pinhole", "image_width": 824, "image_height": 449,
                          "fx": 425.0, "fy": -1, "cx": 411.5, "cy": 224.0,
                          "baseline_m": 0.05})"),
              HasSubstr("field 'fy': expected a positive number"));
  EXPECT_THAT(ErrorOf(R"({"camera_model": "pinhole", "image_width": 824, "image_height": 449,
                          "fx": 425.0, "fy": 425.0, "cx": 411.5, "cy": 224.0,
                          "baseline_m": -0.05})"),
              HasSubstr("calibration.json: field 'baseline_m': expected a positive number"));
  EXPECT_THAT(ErrorOf(R"({"camera_model": "pinhole", "image_width": 0, "image_height": 449,
                          "fx": 425.0, "fy": 425.0, "cx": 411.5, "cy": 224.0,
                          "baseline_m": 0.05})"),
              HasSubstr("field 'image_width': expected a positive number"));
}

TEST(CalibrationTest, UnknownModel) {
  EXPECT_THAT(ErrorOf(R"({"camera_model": "fisheye", "image_width": 8, "image_height": 4})"),
              HasSubstr("field 'camera_model': expected \"pinhole\" or \"pinhole_radtan\""));
}

TEST(CalibrationTest, RadtanFieldErrors) {
  const testing::RawStereoScene scene = testing::MakeRawStereoScene();
  std::string json = testing::RadtanCalibrationJson(scene);
  // Drop right_K.
  std::string missing = json;
  const size_t start = missing.find("  \"right_K\"");
  missing.erase(start, missing.find('\n', start) - start + 1);
  EXPECT_THAT(ErrorOf(missing), HasSubstr("calibration.json: missing field 'right_K'"));
  std::string short_k = json;
  short_k.replace(short_k.find(", 1],\n  \"left_distortion\""), 4, "]");
  EXPECT_THAT(ErrorOf(short_k), HasSubstr("field 'left_K': expected 9 numbers, got 8"));
  std::string bad_distortion = json;
  const size_t d = bad_distortion.find("\"left_distortion\": [") + 20;
  bad_distortion.insert(d, "0.1, 0.2, ");
  EXPECT_THAT(ErrorOf(bad_distortion),
              HasSubstr("field 'left_distortion': expected 4 or 5 radtan coefficients"));
}

// Projects the scene's dots with the reported rectified rig and finds them in the rectified
// images: this checks both that rows are aligned and that the reported rig is the right one.
void ExpectRectifiedDotsWhereTheRigSays(const testing::RawStereoScene& scene,
                                        const Calibration& calibration, const cv::Mat& left,
                                        const cv::Mat& right) {
  const std::vector<Eigen::Vector2d> left_blobs = testing::FindBlobCentroids(left);
  const std::vector<Eigen::Vector2d> right_blobs = testing::FindBlobCentroids(right);
  int found = 0;
  double worst_row_difference = 0.0, worst_error = 0.0;
  for (const Eigen::Vector3d& dot : scene.dots_in_left) {
    const Eigen::Vector3d dot_in_rectified = calibration.rectified_from_raw_left * dot;
    const Eigen::Vector3d expected = calibration.rig.ProjectStereo(dot_in_rectified);
    Eigen::Vector2d in_left, in_right;
    if (!testing::NearestCentroid(left_blobs, expected.head<2>(), 2.0, &in_left)) continue;
    ASSERT_TRUE(testing::NearestCentroid(right_blobs, Eigen::Vector2d(expected.z(), expected.y()),
                                         2.0, &in_right))
        << "dot seen in the left image at " << in_left.transpose() << " but not in the right";
    ++found;
    worst_row_difference = std::max(worst_row_difference, std::abs(in_left.y() - in_right.y()));
    worst_error = std::max({worst_error, (in_left - expected.head<2>()).norm(),
                            (in_right - Eigen::Vector2d(expected.z(), expected.y())).norm()});
  }
  std::printf("rectified dots: %d found, worst row difference %.4f px, worst error %.4f px\n",
              found, worst_row_difference, worst_error);
  EXPECT_GE(found, 12) << "of " << scene.dots_in_left.size() << " dots";
  EXPECT_LT(worst_row_difference, 0.2) << "rectified rows are not aligned";
  EXPECT_LT(worst_error, 0.25) << "dots are not where the reported rectified rig projects them";
}

TEST(CalibrationTest, RawRowsOfTheSyntheticPairAreMisaligned) {
  // The premise of the rectification tests: without rectification, rows disagree.
  const testing::RawStereoScene scene = testing::MakeRawStereoScene();
  const std::vector<Eigen::Vector2d> left = testing::FindBlobCentroids(RenderRawImage(scene, 0));
  const std::vector<Eigen::Vector2d> right = testing::FindBlobCentroids(RenderRawImage(scene, 1));
  ASSERT_EQ(left.size(), scene.dots_in_left.size());
  ASSERT_EQ(right.size(), scene.dots_in_left.size());
  double worst = 0.0;
  for (const Eigen::Vector2d& l : left) {
    double best = 1e9;
    for (const Eigen::Vector2d& r : right) {
      if (std::abs(r.x() - l.x()) < 40) best = std::min(best, std::abs(r.y() - l.y()));
    }
    worst = std::max(worst, best);
  }
  EXPECT_GT(worst, 3.0);
}

TEST(CalibrationTest, RadtanFlightComesOutRectifiedAndTheRectifiedRigIsReported) {
  const testing::RawStereoScene scene = testing::MakeRawStereoScene();
  TempDir dir;
  WriteTextFile(dir.File("calibration.json"), testing::RadtanCalibrationJson(scene));
  WriteTextFile(dir.File("frames.csv"), "timestamp_s,left,right\n0.0,l.png,r.png\n");
  testing::WriteImage(dir.File("l.png"), RenderRawImage(scene, 0));
  testing::WriteImage(dir.File("r.png"), RenderRawImage(scene, 1));
  FlightReader reader(dir.path(), FlightReaderOptions{});
  const Calibration& calibration = reader.calibration();
  EXPECT_TRUE(calibration.needs_rectification);
  EXPECT_EQ(calibration.rig.width, scene.width);
  EXPECT_EQ(calibration.rig.height, scene.height);
  // The baseline is the distance between the camera centres, whatever the rotations.
  EXPECT_NEAR(calibration.rig.baseline_m, scene.right_from_left_translation.norm(), 1e-9);
  EXPECT_GT(calibration.rig.fx, 250.0);
  EXPECT_DOUBLE_EQ(calibration.rig.fx, calibration.rig.fy);
  EXPECT_NEAR(calibration.rectified_from_raw_left.determinant(), 1.0, 1e-9);
  StereoFrame frame;
  ASSERT_TRUE(reader.LoadFrame(0, &frame));
  ASSERT_EQ(frame.left_gray.type(), CV_8UC1);
  ASSERT_EQ(frame.left_gray.cols, scene.width);
  ExpectRectifiedDotsWhereTheRigSays(scene, calibration, frame.left_gray, frame.right_gray);
  // The colour image is rectified with the left map too.
  ASSERT_EQ(frame.left_color.type(), CV_8UC3);
  cv::Mat color_as_gray;
  cv::extractChannel(frame.left_color, color_as_gray, 0);
  EXPECT_EQ(cv::norm(color_as_gray, frame.left_gray, cv::NORM_INF), 0.0);
}

TEST(CalibrationTest, RadtanLeverArmIsRotatedIntoTheRectifiedFrame) {
  const testing::RawStereoScene scene = testing::MakeRawStereoScene();
  std::string json = testing::RadtanCalibrationJson(scene);
  json.insert(json.rfind('}'), ", \"gps_lever_arm_m\": [0.0, -0.3, 0.1]\n");
  TempDir dir;
  WriteTextFile(dir.File("calibration.json"), json);
  const Calibration calibration = ReadCalibrationJson(dir.File("calibration.json"));
  const Eigen::Vector3d expected =
      calibration.rectified_from_raw_left * Eigen::Vector3d(0.0, -0.3, 0.1);
  EXPECT_TRUE(calibration.rig.gps_lever_arm_m.isApprox(expected, 1e-12));
  EXPECT_FALSE(calibration.rig.gps_lever_arm_m.isApprox(Eigen::Vector3d(0.0, -0.3, 0.1), 1e-4));
}

TEST(CalibrationTest, VerticalBaselineIsRejected) {
  cv::Mat k = (cv::Mat_<double>(3, 3) << 300, 0, 160, 0, 300, 120, 0, 0, 1);
  cv::Mat dist = cv::Mat::zeros(1, 4, CV_64F);
  cv::Mat rotation = cv::Mat::eye(3, 3, CV_64F);
  cv::Mat translation = (cv::Mat_<double>(3, 1) << 0.0, -0.1, 0.0);
  try {
    RectifyStereoPair(k, dist, k, dist, rotation, translation, 320, 240, "calib.json");
    FAIL();
  } catch (const InputError& error) {
    EXPECT_THAT(error.what(), HasSubstr("calib.json: right-from-left translation is not mainly"));
  }
}

}  // namespace
}  // namespace pavemap
