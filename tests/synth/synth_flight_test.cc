// The flight directory written by RenderSynthFlight / the CLI: layout of DESIGN.md, readable
// by io's FlightReader, timestamps i/30, disparity encoding, determinism.

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <iterator>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <sstream>

#include "core/error.h"
#include "geo/gps_log.h"
#include "io/flight_reader.h"
#include "io/json_file.h"
#include "io/trajectory_io.h"
#include "support/test_support.h"
#include "synth/synth.h"

namespace pavemap {
namespace {

namespace fs = std::filesystem;

SynthFlightOptions TinyFlight(int seed) {
  SynthFlightOptions options;
  options.seed = seed;
  options.duration_s = 1.0;
  options.max_frames = 4;
  options.disparity_every_n = 2;
  return options;
}

std::string ReadBytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

TEST(SynthFlight, WritesTheFlightDirectory) {
  testing::TempDir dir;
  const std::string flight = dir.File("f");
  const SynthFlightSummary summary = RenderSynthFlight(TinyFlight(1), flight);
  EXPECT_EQ(summary.num_frames, 4);
  for (const char* file :
       {"calibration.json", "frames.csv", "gps.csv", "groundtruth/poses.tum",
        "groundtruth/origin.json", "groundtruth/surface.ply", "groundtruth/damage.json",
        "groundtruth/disparity/000000.png", "groundtruth/disparity/000002.png",
        "left/000003.png", "right/000003.png"}) {
    EXPECT_TRUE(fs::exists(flight + "/" + file)) << file;
  }
  EXPECT_FALSE(fs::exists(flight + "/groundtruth/disparity/000001.png"));

  FlightReader reader(flight, FlightReaderOptions{});
  ASSERT_EQ(reader.num_frames(), 4);
  EXPECT_EQ(reader.rig().width, 824);
  EXPECT_EQ(reader.rig().height, 449);
  EXPECT_DOUBLE_EQ(reader.rig().fx, 425.0);
  EXPECT_DOUBLE_EQ(reader.rig().baseline_m, 0.05);
  for (int i = 0; i < 4; ++i) {
    EXPECT_NEAR(reader.frames()[i].timestamp_s, i / 30.0, 1e-6);
    StereoFrame frame;
    ASSERT_TRUE(reader.LoadFrame(i, &frame));
    EXPECT_EQ(frame.left_gray.size(), cv::Size(824, 449));
  }
  const std::vector<StampedPose> poses = ReadTumTrajectory(flight + "/groundtruth/poses.tum");
  ASSERT_EQ(poses.size(), 4u);
  EXPECT_NEAR(poses[3].timestamp_s, 0.1, 1e-9);
  std::vector<InputWarning> warnings;
  const std::vector<GpsFix> gps =
      ReadGpsCsv(flight + "/gps.csv", BadInputPolicy::kStrict, &warnings);
  ASSERT_EQ(gps.size(), 2u);  // 0.0 and 0.1 s
  EXPECT_NEAR(gps[1].timestamp_s, 0.1, 1e-9);

  // The disparity PNG is the rendered disparity x 256.
  SynthWorld world(TinyFlight(1));
  cv::Mat left, right, disparity;
  world.RenderFrame(2, &left, &right, &disparity);
  const cv::Mat encoded = cv::imread(flight + "/groundtruth/disparity/000002.png",
                                     cv::IMREAD_UNCHANGED);
  ASSERT_EQ(encoded.type(), CV_16UC1);
  for (int v = 0; v < 449; v += 31) {
    for (int u = 0; u < 824; u += 29) {
      EXPECT_NEAR(encoded.at<uint16_t>(v, u) / 256.0, disparity.at<float>(v, u), 0.5 / 256 + 1e-6);
    }
  }
  EXPECT_EQ(cv::norm(left, cv::imread(flight + "/left/000002.png", cv::IMREAD_UNCHANGED),
                     cv::NORM_INF), 0.0);

  const nlohmann::json origin = ReadJsonFile(flight + "/groundtruth/origin.json");
  EXPECT_DOUBLE_EQ(origin.at("latitude_deg").get<double>(), 22.3364);
  const std::string ply = ReadBytes(flight + "/groundtruth/surface.ply");
  EXPECT_EQ(ply.rfind("ply\nformat binary_little_endian 1.0\n", 0), 0u);
  EXPECT_NE(ply.find("property uchar surface_class"), std::string::npos);
  EXPECT_GT(summary.num_surface_points, 5000);
}

TEST(SynthFlight, SameSeedGivesByteIdenticalFiles) {
  testing::TempDir dir;
  RenderSynthFlight(TinyFlight(2), dir.File("a"));
  RenderSynthFlight(TinyFlight(2), dir.File("b"));
  RenderSynthFlight(TinyFlight(3), dir.File("c"));
  int compared = 0;
  for (const auto& entry : fs::recursive_directory_iterator(dir.File("a"))) {
    if (!entry.is_regular_file()) continue;
    const std::string relative = fs::relative(entry.path(), dir.File("a")).string();
    EXPECT_EQ(ReadBytes(entry.path().string()), ReadBytes(dir.File("b") + "/" + relative))
        << relative;
    ++compared;
  }
  EXPECT_GE(compared, 16);
  EXPECT_NE(ReadBytes(dir.File("a") + "/left/000001.png"),
            ReadBytes(dir.File("c") + "/left/000001.png"));
  EXPECT_NE(ReadBytes(dir.File("a") + "/gps.csv"), ReadBytes(dir.File("c") + "/gps.csv"));
}

TEST(SynthFlight, CommandLineWritesDemoFlight) {
  testing::TempDir dir;
  std::string output;
  const int code = testing::RunCommand(testing::PavemapBinary() + " synth -o " + dir.File("demo") +
                                           " --seed 4 --duration-s 0.1 --max-frames 2",
                                       &output);
  ASSERT_EQ(code, 0) << output;
  EXPECT_TRUE(fs::exists(dir.File("demo/left/000001.png")));
  const int bad = testing::RunCommand(
      testing::PavemapBinary() + " synth -o " + dir.File("x") + " --preset nope", &output);
  EXPECT_EQ(bad, 1) << output;
  EXPECT_NE(output.find("unknown synth preset 'nope'"), std::string::npos) << output;
}

TEST(SynthOptions, PresetsAndStrictJson) {
  const std::vector<SynthFlightOptions> demo = PresetFlights(SynthPreset::kDemo);
  ASSERT_EQ(demo.size(), 1u);
  EXPECT_DOUBLE_EQ(demo[0].duration_s, 20.0);
  const std::vector<SynthFlightOptions> bench = PresetFlights(SynthPreset::kBenchmark);
  ASSERT_GE(bench.size(), 5u);
  double min_h = 1e9, max_h = 0, max_v = 0, min_t = 1e9, max_t = 0;
  bool blur_and_outage = false;
  for (const SynthFlightOptions& f : bench) {
    min_h = std::min(min_h, f.trajectory.height_m);
    max_h = std::max(max_h, f.trajectory.height_m);
    max_v = std::max(max_v, f.trajectory.speed_mps);
    min_t = std::min(min_t, f.duration_s);
    max_t = std::max(max_t, f.duration_s);
    blur_and_outage |= f.camera.motion_blur_exposure_s > 0 && f.gps.outage_duration_s > 0;
    EXPECT_NO_THROW(f.Check());
  }
  EXPECT_DOUBLE_EQ(min_h, 2.5);
  EXPECT_DOUBLE_EQ(max_h, 7.0);
  EXPECT_DOUBLE_EQ(max_v, 3.5);
  EXPECT_DOUBLE_EQ(min_t, 60.0);
  EXPECT_DOUBLE_EQ(max_t, 180.0);
  EXPECT_TRUE(blur_and_outage);

  // JSON round trip and unknown keys.
  SynthFlightOptions options;
  options.trajectory.height_m = 4.5;
  options.gps.outage_duration_s = 3.0;
  SynthFlightOptions back;
  SynthFlightOptionsFromJson(nlohmann::json::parse(SynthFlightOptionsToJson(options).dump()),
                             "test", &back);
  EXPECT_DOUBLE_EQ(back.trajectory.height_m, 4.5);
  EXPECT_DOUBLE_EQ(back.gps.outage_duration_s, 3.0);
  EXPECT_THROW(SynthFlightOptionsFromJson(nlohmann::json::parse(R"({"trajectory":{"hieght_m":3}})"),
                                          "test", &back),
               InputError);
}

}  // namespace
}  // namespace pavemap
