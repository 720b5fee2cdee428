#include "stereo/disparity_run.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "io/calibration.h"
#include "io/json_file.h"
#include "stereo/plane_pair_renderer.h"
#include "stereo/stereo_io.h"
#include "support/test_support.h"

namespace pavemap {
namespace {

using testing::AngleDeg;
using testing::TiltedNormal;

// A three-frame flight of a tilted plane at 3 m whose middle frame has a corrupt right image.
class DisparityRunTest : public ::testing::Test {
 protected:
  void SetUp() override {
    rig_.width = 320;
    rig_.height = 240;
    rig_.cx = 159.5;
    rig_.cy = 119.5;
    flight_ = dir_.path() + "/flight";
    std::filesystem::create_directories(flight_ + "/left");
    std::filesystem::create_directories(flight_ + "/right");
    WriteCalibrationJson(flight_ + "/calibration.json", rig_);
    std::string frames = "timestamp_s,left,right\n";
    for (int i = 0; i < 3; ++i) {
      const testing::PlanePair pair = testing::RenderPlanePair(rig_, normal_, 3.0, 10 + i);
      const std::string name = "00000" + std::to_string(i) + ".png";
      cv::imwrite(flight_ + "/left/" + name, pair.left);
      if (i == 1) {
        testing::WriteTextFile(flight_ + "/right/" + name, "this is not a PNG");
      } else {
        cv::imwrite(flight_ + "/right/" + name, pair.right);
      }
      frames += std::to_string(0.1 * i) + ",left/" + name + ",right/" + name + "\n";
    }
    testing::WriteTextFile(flight_ + "/frames.csv", frames);
  }

  testing::TempDir dir_;
  StereoRig rig_;
  std::string flight_;
  const Eigen::Vector3d normal_ = TiltedNormal(10.0, 5.0);
};

TEST_F(DisparityRunTest, WritesMapsPlanesAndSurvivesCorruptFrame) {
  DisparityOptions options;
  options.flight_dir = flight_;
  options.output_dir = dir_.path() + "/out";
  options.stereo.min_depth_m = 2.0;
  options.stereo.max_depth_m = 6.0;
  const DisparitySummary summary = RunDisparity(options);
  EXPECT_EQ(summary.frames_processed, 3);
  EXPECT_EQ(summary.failed_frames, 1);
  EXPECT_EQ(summary.valid_planes, 2);
  EXPECT_FALSE(summary.warnings.empty());

  const std::vector<PlaneRecord> planes = ReadPlanesCsv(options.output_dir + "/planes.csv");
  ASSERT_EQ(planes.size(), 3u);
  EXPECT_TRUE(planes[0].plane.valid);
  EXPECT_FALSE(planes[1].plane.valid);
  EXPECT_FALSE(planes[1].plane.invalid_reason.empty());
  EXPECT_TRUE(planes[2].plane.valid);
  EXPECT_NEAR(planes[2].timestamp_s, 0.2, 1e-9);
  EXPECT_LT(AngleDeg(planes[0].plane.normal_in_cam, normal_), 1.0);
  EXPECT_NEAR(planes[0].plane.distance_m, 3.0, 0.1);

  const cv::Mat disparity = ReadDisparityPng(options.output_dir + "/disparity/000000.png");
  EXPECT_EQ(disparity.size(), cv::Size(320, 240));
  EXPECT_GT(cv::countNonZero(disparity > 0.0f), 0.7 * disparity.total());
  const cv::Mat normals = ReadNormalMapNpy(options.output_dir + "/normals/000002.npy");
  EXPECT_EQ(normals.size(), cv::Size(320, 240));
  EXPECT_TRUE(std::filesystem::exists(options.output_dir + "/normals_color/000000.png"));
  EXPECT_FALSE(std::filesystem::exists(options.output_dir + "/disparity/000001.png"));
  const nlohmann::json report = ReadJsonFile(options.output_dir + "/disparity_report.json");
  EXPECT_EQ(report["failed_frames"].get<int>(), 1);
  EXPECT_FALSE(report["warnings"].empty());
  EXPECT_TRUE(std::filesystem::exists(options.output_dir + "/stereo_options.json"));
}

TEST_F(DisparityRunTest, StrictPolicyFailsOnCorruptFrame) {
  DisparityOptions options;
  options.flight_dir = flight_;
  options.output_dir = dir_.path() + "/strict";
  options.input.bad_frame_policy = BadInputPolicy::kStrict;
  options.write_maps = false;
  EXPECT_THROW(RunDisparity(options), InputError);
}

TEST_F(DisparityRunTest, BadOptionsAreInputErrors) {
  DisparityOptions options;
  options.flight_dir = flight_;
  EXPECT_THROW(RunDisparity(options), InputError);  // no output directory
  options.output_dir = dir_.path() + "/x";
  options.stereo.block_size = 2;
  EXPECT_THROW(RunDisparity(options), InputError);
  options.stereo.block_size = 5;
  options.flight_dir = dir_.path() + "/no_such_flight";
  EXPECT_THROW(RunDisparity(options), InputError);
}

}  // namespace
}  // namespace pavemap
