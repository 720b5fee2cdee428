#include "stereo/stereo_io.h"

#include <gtest/gtest.h>

#include <opencv2/core.hpp>

#include <nlohmann/json.hpp>

#include "core/error.h"
#include "stereo/stereo_options.h"
#include "support/test_support.h"

namespace pavemap {
namespace {

TEST(StereoIoTest, DisparityPngRoundTripKeepsSubpixelAndInvalid) {
  testing::TempDir dir;
  cv::Mat disparity(5, 7, CV_32F, cv::Scalar(0));
  disparity.at<float>(1, 2) = 7.3125f;  // exact in 1/256
  disparity.at<float>(3, 4) = 3.1f;
  disparity.at<float>(4, 6) = -1.0f;  // invalid
  const std::string path = dir.File("d.png");
  WriteDisparityPng(path, disparity);
  const cv::Mat back = ReadDisparityPng(path);
  ASSERT_EQ(back.type(), CV_32FC1);
  EXPECT_FLOAT_EQ(back.at<float>(1, 2), 7.3125f);
  EXPECT_NEAR(back.at<float>(3, 4), 3.1f, 0.5 / 256);
  EXPECT_EQ(back.at<float>(4, 6), 0.0f);
  EXPECT_EQ(back.at<float>(0, 0), 0.0f);
  EXPECT_THROW(ReadDisparityPng(dir.File("missing.png")), InputError);
}

TEST(StereoIoTest, NormalNpyRoundTrip) {
  testing::TempDir dir;
  cv::Mat normals(3, 4, CV_32FC3, cv::Scalar::all(0));
  normals.at<cv::Vec3f>(2, 1) = cv::Vec3f(0.6f, 0.0f, -0.8f);
  const std::string path = dir.File("n.npy");
  WriteNormalMapNpy(path, normals);
  const cv::Mat back = ReadNormalMapNpy(path);
  ASSERT_EQ(back.type(), CV_32FC3);
  ASSERT_EQ(back.size(), normals.size());
  EXPECT_EQ(cv::norm(back - normals, cv::NORM_INF), 0.0);
  // The header is 64-byte aligned as numpy requires.
  const std::string bytes = testing::ReadTextFile(path);
  EXPECT_EQ((bytes.size() - 3 * 4 * 3 * 4) % 64, 0u);
  testing::WriteTextFile(dir.File("bad.npy"), "not numpy");
  EXPECT_THROW(ReadNormalMapNpy(dir.File("bad.npy")), InputError);

  const cv::Mat color = NormalMapToColor(normals);
  EXPECT_EQ(color.at<cv::Vec3b>(0, 0), cv::Vec3b(0, 0, 0));
  const cv::Vec3b facing = color.at<cv::Vec3b>(2, 1);
  EXPECT_EQ(facing[2], 204);  // R from n.x = 0.6
  EXPECT_NEAR(facing[0], 229.5, 1.0);  // B from -n.z = 0.8
}

TEST(StereoIoTest, PlanesCsvRoundTrip) {
  testing::TempDir dir;
  std::vector<PlaneRecord> records(2);
  records[0].frame = 0;
  records[0].timestamp_s = 0.5;
  records[0].plane.normal_in_cam = Eigen::Vector3d(0, 0.6, -0.8);
  records[0].plane.distance_m = 3.25;
  records[0].plane.inlier_ratio = 0.9;
  records[0].plane.rms_m = 0.01;
  records[0].plane.valid = true;
  records[1].frame = 4;
  records[1].timestamp_s = 1.0;
  records[1].plane.invalid_reason = "scene not planar, really";
  const std::string path = dir.File("planes.csv");
  WritePlanesCsv(path, records);
  EXPECT_EQ(testing::ReadTextFile(path).substr(0, 62),
            "frame,timestamp_s,nx,ny,nz,d,inlier_ratio,rms_m,valid,reason\n0");
  const std::vector<PlaneRecord> back = ReadPlanesCsv(path);
  ASSERT_EQ(back.size(), 2u);
  EXPECT_EQ(back[0].frame, 0);
  EXPECT_TRUE(back[0].plane.valid);
  EXPECT_NEAR((back[0].plane.normal_in_cam - records[0].plane.normal_in_cam).norm(), 0.0, 1e-9);
  EXPECT_DOUBLE_EQ(back[0].plane.distance_m, 3.25);
  EXPECT_EQ(back[1].frame, 4);
  EXPECT_FALSE(back[1].plane.valid);
  EXPECT_EQ(back[1].plane.invalid_reason, "scene not planar; really");

  testing::WriteTextFile(dir.File("bad.csv"),
                         "frame,timestamp_s,nx,ny,nz,d,inlier_ratio,rms_m,valid\n"
                         "0,0,0,0,-1,3,1,0,2\n");
  try {
    ReadPlanesCsv(dir.File("bad.csv"));
    FAIL() << "expected InputError";
  } catch (const InputError& error) {
    EXPECT_NE(std::string(error.what()).find("bad.csv:2"), std::string::npos) << error.what();
  }
}

TEST(StereoIoTest, OptionsJsonRoundTripAndUnknownKey) {
  StereoOptions options;
  options.mode = SgbmMode::kHh4;
  options.block_size = 7;
  options.plane_space = PlaneFitSpace::kMetric;
  const nlohmann::ordered_json json = StereoOptionsToJson(options);
  StereoOptions back;
  StereoOptionsFromJson(nlohmann::json::parse(json.dump()), "test", &back);
  EXPECT_EQ(back.mode, SgbmMode::kHh4);
  EXPECT_EQ(back.block_size, 7);
  EXPECT_EQ(back.plane_space, PlaneFitSpace::kMetric);
  EXPECT_EQ(StereoOptionsToJson(back).dump(), json.dump());

  nlohmann::json bad = nlohmann::json::parse(json.dump());
  bad["blocksize"] = 3;
  EXPECT_THROW(StereoOptionsFromJson(bad, "test", &back), InputError);
  bad = nlohmann::json::parse(json.dump());
  bad["mode"] = "fast";
  try {
    StereoOptionsFromJson(bad, "cfg.json", &back);
    FAIL();
  } catch (const InputError& error) {
    EXPECT_NE(std::string(error.what()).find("sgbm_3way"), std::string::npos);
  }
}

}  // namespace
}  // namespace pavemap
