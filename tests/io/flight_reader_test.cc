#include "io/flight_reader.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <functional>
#include <nlohmann/json.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/core/eigen.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "core/error.h"
#include "io/flight_fixture.h"
#include "support/test_support.h"

namespace pavemap {
namespace {
namespace fs = std::filesystem;

using ::testing::HasSubstr;
using testing::TempDir;
using testing::WriteTextFile;

FlightReaderOptions Policy(BadInputPolicy policy) {
  FlightReaderOptions options;
  options.bad_frame_policy = policy;
  return options;
}

// The InputError message of opening `dir`, or "(no error)".
std::string OpenError(const std::string& dir, const FlightReaderOptions& options = {}) {
  try {
    FlightReader reader(dir, options);
  } catch (const InputError& error) {
    return error.what();
  }
  return "(no error)";
}

// --- pavemap layout ----------------------------------------------------------------------

TEST(FlightReaderTest, ReadsAValidFlightFrameByFrame) {
  TempDir dir;
  testing::WritePavemapFlight(dir.path(), {});
  FlightReader reader(dir.path(), {});
  EXPECT_EQ(reader.layout(), FlightLayout::kPavemap);
  EXPECT_EQ(reader.frame_list_path(), dir.File("frames.csv"));
  ASSERT_EQ(reader.num_frames(), 3);
  EXPECT_EQ(reader.rig().width, 64);
  EXPECT_DOUBLE_EQ(reader.rig().fx, 40.0);
  EXPECT_DOUBLE_EQ(reader.frames()[2].timestamp_s, 0.2);
  EXPECT_EQ(reader.frames()[2].line, 4);
  for (int i = 0; i < 3; ++i) {
    StereoFrame frame;
    ASSERT_TRUE(reader.LoadFrame(i, &frame));
    EXPECT_EQ(frame.index, i);
    ASSERT_EQ(frame.left_gray.type(), CV_8UC1);
    ASSERT_EQ(frame.right_gray.size(), cv::Size(64, 48));
    const cv::Mat expected = testing::NoiseImage(64, 48, 1, 2 * i + 1);
    EXPECT_EQ(cv::norm(frame.left_gray, expected, cv::NORM_INF), 0.0);
    EXPECT_EQ(frame.left_color.type(), CV_8UC3);  // gray replicated for the map colours
  }
  EXPECT_TRUE(reader.warnings().empty());
  EXPECT_EQ(reader.gps_path(), "");
  EXPECT_EQ(reader.groundtruth_poses_path(), "");
}

TEST(FlightReaderTest, ColourInputIsConvertedToGrayAndKept) {
  TempDir dir;
  testing::PavemapFlightSpec spec;
  spec.channels = 3;
  spec.with_gps = true;
  testing::WritePavemapFlight(dir.path(), spec);
  FlightReader reader(dir.path(), {});
  StereoFrame frame;
  ASSERT_TRUE(reader.LoadFrame(1, &frame));
  const cv::Mat color = testing::NoiseImage(64, 48, 3, 3);
  cv::Mat gray;
  cv::cvtColor(color, gray, cv::COLOR_BGR2GRAY);
  EXPECT_EQ(cv::norm(frame.left_gray, gray, cv::NORM_INF), 0.0);
  EXPECT_EQ(cv::norm(frame.left_color, color, cv::NORM_INF), 0.0);
  EXPECT_EQ(reader.gps_path(), dir.File("gps.csv"));

  FlightReaderOptions no_color;
  no_color.keep_color = false;
  FlightReader gray_only(dir.path(), no_color);
  ASSERT_TRUE(gray_only.LoadFrame(0, &frame));
  EXPECT_TRUE(frame.left_color.empty());
}

TEST(FlightReaderTest, MissingDirectory) {
  EXPECT_EQ(OpenError("/no/such/flight"), "/no/such/flight: no such flight directory");
  TempDir dir;
  WriteTextFile(dir.File("file"), "x");
  EXPECT_THAT(OpenError(dir.File("file")), HasSubstr("/file: is not a directory"));
}

TEST(FlightReaderTest, DirectoryOfNoKnownLayout) {
  TempDir dir;
  EXPECT_THAT(OpenError(dir.path()),
              HasSubstr(dir.path() + ": not a flight directory: expected calibration.json"));
}

TEST(FlightReaderTest, MissingCalibrationOrFrameList) {
  TempDir dir;
  testing::WritePavemapFlight(dir.path(), {});
  fs::remove(dir.File("calibration.json"));
  EXPECT_THAT(OpenError(dir.path()),
              HasSubstr(dir.File("calibration.json") + ": cannot open (missing or unreadable)"));
  testing::WritePavemapFlight(dir.path(), {});
  fs::remove(dir.File("frames.csv"));
  EXPECT_THAT(OpenError(dir.path()),
              HasSubstr(dir.File("frames.csv") + ": cannot open (missing or unreadable)"));
}

TEST(FlightReaderTest, MalformedCalibrationJsonNamesTheFile) {
  TempDir dir;
  testing::WritePavemapFlight(dir.path(), {});
  WriteTextFile(dir.File("calibration.json"), "{\"camera_model\": \"pinhole\",");
  EXPECT_THAT(OpenError(dir.path()), HasSubstr(dir.File("calibration.json") + ": malformed JSON"));
}

TEST(FlightReaderTest, ImageSizeDiffersFromCalibration) {
  TempDir dir;
  testing::WritePavemapFlight(dir.path(), {});
  WriteTextFile(dir.File("calibration.json"), testing::PavemapCalibrationJson(80, 48));
  // A size mismatch means the calibration does not belong to the images: an error under
  // every policy.
  for (BadInputPolicy policy : {BadInputPolicy::kSkip, BadInputPolicy::kStrict}) {
    const std::string error = OpenError(dir.path(), Policy(policy));
    EXPECT_THAT(error, HasSubstr(dir.File("frames.csv") + ":2: image "));
    EXPECT_THAT(error, HasSubstr("left/000000.png is 64x48 but the calibration ("));
    EXPECT_THAT(error, HasSubstr("calibration.json) expects 80x48"));
  }
}

TEST(FlightReaderTest, LeftAndRightSizesDiffer) {
  TempDir dir;
  testing::WritePavemapFlight(dir.path(), {});
  testing::WriteImage(dir.File("right/000000.png"), testing::NoiseImage(60, 48, 1, 7));
  const std::string error = OpenError(dir.path());
  EXPECT_THAT(error, HasSubstr(dir.File("frames.csv") + ":2: right image "));
  EXPECT_THAT(error, HasSubstr("right/000000.png is 60x48 but the left image is 64x48"));
}

TEST(FlightReaderTest, MissingImageStrictFailsOnOpenNamingTheLine) {
  TempDir dir;
  testing::WritePavemapFlight(dir.path(), {});
  fs::remove(dir.File("right/000002.png"));
  // Strict checks every listed file on open, so a long run cannot fail at the end.
  EXPECT_EQ(OpenError(dir.path(), Policy(BadInputPolicy::kStrict)),
            dir.File("frames.csv") + ":4: image " + dir.File("right/000002.png") +
                " is missing (frame 2)");
}

TEST(FlightReaderTest, MissingImageSkipRecordsAWarningWithTheLine) {
  TempDir dir;
  testing::WritePavemapFlight(dir.path(), {});
  fs::remove(dir.File("left/000001.png"));
  FlightReader reader(dir.path(), Policy(BadInputPolicy::kSkip));
  StereoFrame frame;
  EXPECT_TRUE(reader.LoadFrame(0, &frame));
  EXPECT_FALSE(reader.LoadFrame(1, &frame));
  EXPECT_TRUE(reader.LoadFrame(2, &frame));
  EXPECT_EQ(frame.index, 2);
  ASSERT_EQ(reader.warnings().size(), 1u);
  EXPECT_EQ(reader.warnings()[0].file, dir.File("frames.csv"));
  EXPECT_EQ(reader.warnings()[0].line, 3);
  EXPECT_EQ(reader.warnings()[0].message,
            "image " + dir.File("left/000001.png") + " is missing (frame 1); frame skipped");
}

// Each corruption of frame 1's image, under both policies.
void ExpectCorruptFrameHandled(const std::function<void(const TempDir&)>& corrupt,
                               const std::string& expected_problem) {
  TempDir dir;
  testing::WritePavemapFlight(dir.path(), {});
  corrupt(dir);
  {
    FlightReader reader(dir.path(), Policy(BadInputPolicy::kStrict));
    StereoFrame frame;
    EXPECT_TRUE(reader.LoadFrame(0, &frame));
    try {
      reader.LoadFrame(1, &frame);
      ADD_FAILURE() << "strict: no error for " << expected_problem;
    } catch (const InputError& error) {
      EXPECT_THAT(error.what(), HasSubstr(dir.File("frames.csv") + ":3: "));
      EXPECT_THAT(error.what(), HasSubstr(expected_problem));
    }
  }
  FlightReader reader(dir.path(), Policy(BadInputPolicy::kSkip));
  StereoFrame frame;
  EXPECT_FALSE(reader.LoadFrame(1, &frame));
  ASSERT_EQ(reader.warnings().size(), 1u);
  EXPECT_EQ(reader.warnings()[0].line, 3);
  EXPECT_THAT(reader.warnings()[0].message, HasSubstr(expected_problem));
  EXPECT_THAT(reader.warnings()[0].message, HasSubstr("frame skipped"));
  EXPECT_TRUE(reader.LoadFrame(2, &frame));
}

TEST(FlightReaderTest, UnreadableImage) {
  ExpectCorruptFrameHandled(
      [](const TempDir& dir) { WriteTextFile(dir.File("left/000001.png"), "not a png at all"); },
      "left/000001.png is unreadable or truncated (frame 1)");
}

TEST(FlightReaderTest, TruncatedImage) {
  ExpectCorruptFrameHandled(
      [](const TempDir& dir) { testing::TruncateFileToHalf(dir.File("right/000001.png")); },
      "right/000001.png is unreadable or truncated (frame 1)");
}

TEST(FlightReaderTest, SixteenBitImage) {
  ExpectCorruptFrameHandled(
      [](const TempDir& dir) {
        testing::WriteImage(dir.File("left/000001.png"), cv::Mat(48, 64, CV_16UC1, cv::Scalar(9)));
      },
      "left/000001.png: expected 8 bits per channel");
}

TEST(FlightReaderTest, WrongSizedLaterFrame) {
  ExpectCorruptFrameHandled(
      [](const TempDir& dir) {
        testing::WriteImage(dir.File("left/000001.png"), testing::NoiseImage(32, 48, 1, 1));
        testing::WriteImage(dir.File("right/000001.png"), testing::NoiseImage(32, 48, 1, 1));
      },
      "is 32x48 but the calibration");
}

TEST(FlightReaderTest, CorruptFirstFrameUnderSkipIsSkipped) {
  TempDir dir;
  testing::WritePavemapFlight(dir.path(), {});
  testing::TruncateFileToHalf(dir.File("left/000000.png"));
  EXPECT_THAT(OpenError(dir.path(), Policy(BadInputPolicy::kStrict)),
              HasSubstr(dir.File("frames.csv") + ":2: image "));
  FlightReader reader(dir.path(), Policy(BadInputPolicy::kSkip));
  StereoFrame frame;
  EXPECT_FALSE(reader.LoadFrame(0, &frame));
  EXPECT_TRUE(reader.LoadFrame(1, &frame));
  ASSERT_EQ(reader.warnings().size(), 1u);
  EXPECT_EQ(reader.warnings()[0].line, 2);
}

TEST(FlightReaderTest, NoReadableFrameAtAll) {
  TempDir dir;
  testing::WritePavemapFlight(dir.path(), {});
  for (int i = 0; i < 3; ++i) fs::remove(dir.File("right/00000" + std::to_string(i) + ".png"));
  EXPECT_THAT(OpenError(dir.path(), Policy(BadInputPolicy::kSkip)),
              HasSubstr(dir.File("frames.csv") + ": no frame of the flight is readable"));
}

TEST(FlightReaderTest, NonMonotonicAndDuplicateTimestamps) {
  TempDir dir;
  testing::WritePavemapFlight(dir.path(), {});
  WriteTextFile(dir.File("frames.csv"),
                "timestamp_s,left,right\n0.0,left/000000.png,right/000000.png\n"
                "0.2,left/000001.png,right/000001.png\n0.1,left/000002.png,right/000002.png\n");
  EXPECT_THAT(OpenError(dir.path()),
              HasSubstr(dir.File("frames.csv") + ":4: non-monotonic timestamp 0.100000"));
  WriteTextFile(dir.File("frames.csv"),
                "timestamp_s,left,right\n0.0,left/000000.png,right/000000.png\n"
                "0.0,left/000001.png,right/000001.png\n");
  EXPECT_THAT(OpenError(dir.path()),
              HasSubstr(dir.File("frames.csv") + ":3: duplicate timestamp 0.000000"));
}

TEST(FlightReaderTest, EmptySequence) {
  TempDir dir;
  testing::WritePavemapFlight(dir.path(), {});
  WriteTextFile(dir.File("frames.csv"), "timestamp_s,left,right\n");
  EXPECT_EQ(OpenError(dir.path()),
            dir.File("frames.csv") + ": empty sequence: the flight lists no frames");
  WriteTextFile(dir.File("frames.csv"), "");
  EXPECT_THAT(OpenError(dir.path()), HasSubstr("frames.csv: empty file: expected a header row"));
}

TEST(FlightReaderTest, MalformedFrameList) {
  TempDir dir;
  testing::WritePavemapFlight(dir.path(), {});
  WriteTextFile(dir.File("frames.csv"), "timestamp_s,left\n0.0,left/000000.png\n");
  EXPECT_THAT(OpenError(dir.path()),
              HasSubstr("frames.csv:1: missing column 'right' (header is 'timestamp_s,left')"));
  WriteTextFile(dir.File("frames.csv"),
                "timestamp_s,left,right\nzero,left/000000.png,right/000000.png\n");
  EXPECT_THAT(OpenError(dir.path()),
              HasSubstr("frames.csv:2: column 'timestamp_s': expected a finite number, got 'zero'"));
  WriteTextFile(dir.File("frames.csv"),
                "timestamp_s,left,right\nnan,left/000000.png,right/000000.png\n");
  EXPECT_THAT(OpenError(dir.path()),
              HasSubstr("frames.csv:2: column 'timestamp_s': expected a finite number, got 'nan'"));
  WriteTextFile(dir.File("frames.csv"), "timestamp_s,left,right\n0.0,left/000000.png\n");
  EXPECT_THAT(OpenError(dir.path()), HasSubstr("frames.csv:2: expected 3 comma-separated values"));
}

TEST(FlightReaderTest, LayoutOptionRoundTripsThroughJson) {
  FlightReaderOptions options;
  options.layout = FlightLayout::kEuroc;
  options.bad_frame_policy = BadInputPolicy::kStrict;
  options.keep_color = false;
  FlightReaderOptions read;
  FlightReaderOptionsFromJson(nlohmann::json::parse(FlightReaderOptionsToJson(options).dump()),
                              "test", &read);
  EXPECT_EQ(read.layout, FlightLayout::kEuroc);
  EXPECT_EQ(read.bad_frame_policy, BadInputPolicy::kStrict);
  EXPECT_EQ(read.bad_gps_row_policy, BadInputPolicy::kSkip);
  EXPECT_FALSE(read.keep_color);
  try {
    FlightReaderOptionsFromJson(nlohmann::json::parse(R"({"layout": "colmap"})"), "cfg", &read);
    FAIL();
  } catch (const InputError& error) {
    EXPECT_THAT(error.what(), HasSubstr("cfg: field 'layout': unknown flight layout 'colmap'"));
  }
  try {
    FlightReaderOptionsFromJson(nlohmann::json::parse(R"({"policy": "skip"})"), "cfg", &read);
    FAIL();
  } catch (const InputError& error) {
    EXPECT_THAT(error.what(), HasSubstr("cfg: unknown key 'policy'"));
  }
}

// --- KITTI odometry ----------------------------------------------------------------------

TEST(FlightReaderTest, ReadsTheKittiOdometryLayout) {
  TempDir dir;
  testing::KittiFlightSpec spec;
  testing::WriteKittiFlight(dir.path(), spec);
  EXPECT_EQ(DetectFlightLayout(dir.path()), FlightLayout::kKitti);
  FlightReader reader(dir.path(), {});
  EXPECT_EQ(reader.layout(), FlightLayout::kKitti);
  EXPECT_EQ(reader.frame_list_path(), dir.File("times.txt"));
  ASSERT_EQ(reader.num_frames(), spec.num_frames);
  const StereoRig& rig = reader.rig();
  EXPECT_EQ(rig.width, spec.width);
  EXPECT_EQ(rig.height, spec.height);
  EXPECT_DOUBLE_EQ(rig.fx, spec.fx);
  EXPECT_DOUBLE_EQ(rig.fy, spec.fy);
  EXPECT_DOUBLE_EQ(rig.cx, spec.cx);
  EXPECT_DOUBLE_EQ(rig.cy, spec.cy);
  EXPECT_NEAR(rig.baseline_m, spec.baseline_m, 1e-12);
  EXPECT_FALSE(reader.calibration().needs_rectification);
  EXPECT_NEAR(reader.frames()[3].timestamp_s, 3 * 0.103638, 1e-9);
  StereoFrame frame;
  ASSERT_TRUE(reader.LoadFrame(3, &frame));
  EXPECT_EQ(cv::norm(frame.left_gray, testing::NoiseImage(spec.width, spec.height, 1, 13),
                     cv::NORM_INF),
            0.0);
  EXPECT_EQ(cv::norm(frame.right_gray, testing::NoiseImage(spec.width, spec.height, 1, 103),
                     cv::NORM_INF),
            0.0);
}

TEST(FlightReaderTest, KittiValidation) {
  TempDir dir;
  testing::WriteKittiFlight(dir.path(), {});
  const std::string calib = testing::ReadTextFile(dir.File("calib.txt"));
  // Without P1 there is no baseline.
  WriteTextFile(dir.File("calib.txt"), calib.substr(0, calib.find("P1:")));
  EXPECT_THAT(OpenError(dir.path()),
              HasSubstr(dir.File("calib.txt") + ": missing line 'P1:' (expected the 3x4"));
  WriteTextFile(dir.File("calib.txt"), "P0: 1 2 3\n" + calib.substr(calib.find("P1:")));
  EXPECT_THAT(OpenError(dir.path()),
              HasSubstr("calib.txt:1: 'P0': expected 12 numbers (row-major 3x4), got 3"));
  WriteTextFile(dir.File("calib.txt"), "P0: 1 2 x\n");
  EXPECT_THAT(OpenError(dir.path()), HasSubstr("calib.txt:1: 'P0': expected finite numbers"));
  // P1 with the right camera on the wrong side: a negative baseline.
  testing::KittiFlightSpec swapped;
  swapped.baseline_m = -0.54;
  testing::WriteKittiFlight(dir.path(), swapped);
  EXPECT_THAT(OpenError(dir.path()),
              HasSubstr("calib.txt: field 'baseline_m': expected a positive number"));
  testing::WriteKittiFlight(dir.path(), {});
  WriteTextFile(dir.File("times.txt"), "0.0\n0.2\n0.1\n0.3\n");
  EXPECT_THAT(OpenError(dir.path()), HasSubstr("times.txt:3: non-monotonic timestamp"));
  WriteTextFile(dir.File("times.txt"), "");
  EXPECT_THAT(OpenError(dir.path()), HasSubstr("times.txt: empty sequence"));
  WriteTextFile(dir.File("times.txt"), "0.0\n0.1\n0.2\n0.3\n0.4\n");  // one more than images
  EXPECT_THAT(OpenError(dir.path(), Policy(BadInputPolicy::kStrict)),
              HasSubstr("times.txt:5: image " + dir.File("image_0/000004.png") + " is missing"));
}

TEST(FlightReaderTest, LayoutCanBeForced) {
  TempDir dir;
  testing::WriteKittiFlight(dir.path(), {});
  FlightReaderOptions options;
  options.layout = FlightLayout::kKitti;
  EXPECT_EQ(FlightReader(dir.path(), options).layout(), FlightLayout::kKitti);
  // Forcing a layout the directory is not in fails on that layout's files.
  options.layout = FlightLayout::kPavemap;
  EXPECT_THAT(OpenError(dir.path(), options), HasSubstr("calibration.json: cannot open"));
  options.layout = FlightLayout::kEuroc;
  EXPECT_THAT(OpenError(dir.path(), options), HasSubstr("mav0/cam0/sensor.yaml: cannot open"));
}

// --- EuRoC MAV ---------------------------------------------------------------------------

TEST(FlightReaderTest, ReadsAndRectifiesTheEurocLayout) {
  const testing::RawStereoScene scene = testing::MakeRawStereoScene();
  TempDir dir;
  testing::WriteEurocFlight(dir.path(), scene, 2);
  EXPECT_EQ(DetectFlightLayout(dir.path()), FlightLayout::kEuroc);
  FlightReader reader(dir.path(), {});
  EXPECT_EQ(reader.layout(), FlightLayout::kEuroc);
  EXPECT_EQ(reader.frame_list_path(), dir.File("mav0/cam0/data.csv"));
  ASSERT_EQ(reader.num_frames(), 2);
  // data.csv is in nanoseconds.
  EXPECT_NEAR(reader.frames()[0].timestamp_s, 1403636579.763555584, 1e-6);
  EXPECT_NEAR(reader.frames()[1].timestamp_s - reader.frames()[0].timestamp_s, 0.05, 1e-6);
  EXPECT_EQ(reader.frames()[1].line, 3);
  // The rig is what OpenCV's rectification of the scene's raw pair gives: T_BS of the two
  // cameras were composed into right_from_left correctly.
  cv::Mat rotation, translation;
  cv::eigen2cv(scene.right_from_left_rotation, rotation);
  cv::eigen2cv(scene.right_from_left_translation, translation);
  const Calibration expected =
      RectifyStereoPair(scene.k_left, scene.dist_left, scene.k_right, scene.dist_right, rotation,
                        translation, scene.width, scene.height, "expected");
  const StereoRig& rig = reader.rig();
  EXPECT_TRUE(reader.calibration().needs_rectification);
  EXPECT_NEAR(rig.fx, expected.rig.fx, 1e-6);
  EXPECT_NEAR(rig.cx, expected.rig.cx, 1e-6);
  EXPECT_NEAR(rig.cy, expected.rig.cy, 1e-6);
  EXPECT_NEAR(rig.baseline_m, scene.right_from_left_translation.norm(), 1e-9);
  EXPECT_TRUE(reader.calibration().rectified_from_raw_left.isApprox(
      expected.rectified_from_raw_left, 1e-9));
  StereoFrame frame;
  ASSERT_TRUE(reader.LoadFrame(1, &frame));
  // Rows are aligned after rectification: each dot's row is the same in both images.
  const std::vector<Eigen::Vector2d> left = testing::FindBlobCentroids(frame.left_gray);
  const std::vector<Eigen::Vector2d> right = testing::FindBlobCentroids(frame.right_gray);
  int matched = 0;
  for (const Eigen::Vector3d& dot : scene.dots_in_left) {
    const Eigen::Vector3d uvr =
        rig.ProjectStereo(reader.calibration().rectified_from_raw_left * dot);
    Eigen::Vector2d l, r;
    if (!testing::NearestCentroid(left, uvr.head<2>(), 2.0, &l)) continue;
    ASSERT_TRUE(testing::NearestCentroid(right, Eigen::Vector2d(uvr.z(), uvr.y()), 2.0, &r));
    EXPECT_NEAR(l.y(), r.y(), 0.2);
    ++matched;
  }
  EXPECT_GE(matched, 12);
}

TEST(FlightReaderTest, EurocValidation) {
  const testing::RawStereoScene scene = testing::MakeRawStereoScene();
  TempDir dir;
  testing::WriteEurocFlight(dir.path(), scene, 2);
  const std::string yaml_path = dir.File("mav0/cam1/sensor.yaml");
  const std::string yaml = testing::ReadTextFile(yaml_path);
  const auto with = [&](const std::string& from, const std::string& to) {
    std::string edited = yaml;
    edited.replace(edited.find(from), from.size(), to);
    WriteTextFile(yaml_path, edited);
  };
  with("intrinsics:", "intrinsicz:");
  EXPECT_THAT(OpenError(dir.path()), HasSubstr(yaml_path + ": missing field 'intrinsics'"));
  with("distortion_model: radial-tangential", "distortion_model: equidistant");
  EXPECT_THAT(OpenError(dir.path()),
              HasSubstr(yaml_path + ": field 'distortion_model': expected 'radial-tangential', "
                                    "got 'equidistant'"));
  with("resolution: [320, 240]", "resolution: [320, 200]");
  EXPECT_THAT(OpenError(dir.path()),
              HasSubstr(yaml_path + ": field 'resolution': 320x200 differs from cam0's 320x240"));
  with("resolution: [320, 240]", "resolution: [320]");
  EXPECT_THAT(OpenError(dir.path()),
              HasSubstr(yaml_path + ": field 'resolution': expected a list of 2 numbers"));
  with("T_BS:", "T_SB:");
  EXPECT_THAT(OpenError(dir.path()), HasSubstr(yaml_path + ": missing field 'T_BS'"));
  WriteTextFile(yaml_path, "intrinsics: [1, 2\n  - : x\n");
  EXPECT_THAT(OpenError(dir.path()), HasSubstr(yaml_path + ": malformed YAML"));
  WriteTextFile(yaml_path, yaml);
  EXPECT_EQ(OpenError(dir.path()), "(no error)");

  const std::string csv_path = dir.File("mav0/cam0/data.csv");
  const std::string csv = testing::ReadTextFile(csv_path);
  WriteTextFile(csv_path, csv + csv.substr(csv.find('\n') + 1));  // the rows again
  EXPECT_THAT(OpenError(dir.path()), HasSubstr(csv_path + ":4: non-monotonic timestamp"));
  const size_t first_start = csv.find('\n') + 1;
  const size_t first_end = csv.find('\n', first_start) + 1;
  const std::string first_row = csv.substr(first_start, first_end - first_start);
  WriteTextFile(csv_path, csv.substr(0, first_start) + first_row + first_row);
  EXPECT_THAT(OpenError(dir.path()), HasSubstr(csv_path + ":3: duplicate timestamp"));
  WriteTextFile(csv_path, "#timestamp [ns],filename\n12.5,a.png\n");
  EXPECT_THAT(OpenError(dir.path()),
              HasSubstr(csv_path + ":2: expected a timestamp in integer nanoseconds, got '12.5'"));
  WriteTextFile(csv_path, "#timestamp [ns],filename\n");
  EXPECT_THAT(OpenError(dir.path()), HasSubstr(csv_path + ": empty sequence"));
}

TEST(FlightReaderTest, EurocRightFrameWithoutPartnerIsAMissingImage) {
  const testing::RawStereoScene scene = testing::MakeRawStereoScene();
  TempDir dir;
  testing::WriteEurocFlight(dir.path(), scene, 3);
  const std::string csv_path = dir.File("mav0/cam1/data.csv");
  std::string csv = testing::ReadTextFile(csv_path);
  const size_t last_row = csv.rfind('\n', csv.size() - 2) + 1;
  const std::string stamp = csv.substr(last_row, csv.find(',', last_row) - last_row);
  WriteTextFile(csv_path, csv.substr(0, last_row));
  fs::remove(dir.File("mav0/cam1/data/" + stamp + ".png"));
  FlightReader reader(dir.path(), Policy(BadInputPolicy::kSkip));
  StereoFrame frame;
  EXPECT_FALSE(reader.LoadFrame(2, &frame));
  ASSERT_EQ(reader.warnings().size(), 1u);
  EXPECT_EQ(reader.warnings()[0].file, dir.File("mav0/cam0/data.csv"));
  EXPECT_EQ(reader.warnings()[0].line, 4);
  EXPECT_THAT(reader.warnings()[0].message, HasSubstr("mav0/cam1/data/" + stamp + ".png is missing"));
}

}  // namespace
}  // namespace pavemap
