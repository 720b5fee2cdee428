#include "pipelines/batch.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "core/error.h"
#include "io/json_file.h"
#include "pipelines/pipeline_test_util.h"
#include "pipelines/reconstruct.h"
#include "support/test_support.h"

namespace pavemap {
namespace {
namespace fs = std::filesystem;
using testing::TempDir;
using testing::WriteTextFile;

// A tiny but valid pavemap-layout flight of `frames` noise frames (the batch machinery only;
// the end-to-end tests use synthetic flights).
void MakeTinyFlight(const std::string& dir, int frames) {
  WriteTextFile(dir + "/calibration.json",
                R"({"camera_model":"pinhole","image_width":64,"image_height":48,)"
                R"("fx":50.0,"fy":50.0,"cx":31.5,"cy":23.5,"baseline_m":0.05})");
  std::string list = "timestamp_s,left,right\n";
  cv::RNG rng(7);
  fs::create_directories(dir + "/left");
  fs::create_directories(dir + "/right");
  for (int i = 0; i < frames; ++i) {
    char name[32];
    std::snprintf(name, sizeof(name), "%06d.png", i);
    cv::Mat image(48, 64, CV_8UC1);
    rng.fill(image, cv::RNG::UNIFORM, 0, 255);
    cv::imwrite(dir + "/left/" + name, image);
    cv::imwrite(dir + "/right/" + name, image);
    list += std::to_string(i / 30.0) + ",left/" + name + ",right/" + name + "\n";
  }
  WriteTextFile(dir + "/frames.csv", list);
}

// A real (short, half-resolution) synthetic flight the whole reconstruction succeeds on.
void MakeFlight(const std::string& dir) {
  fs::remove_all(dir);
  testing::CopyTree(testing::SyntheticTestFlight(41, 0.7), dir);
}

BatchOptions TestBatchOptions(const std::string& root, const std::string& out) {
  BatchOptions options;
  options.root_dir = root;
  options.output_dir = out;
  options.pavemap_binary = testing::PavemapBinary();
  options.threads_per_flight = 1;
  return options;
}

const nlohmann::json* FindUnit(const nlohmann::json& report, const std::string& name) {
  for (const nlohmann::json& unit : report["units"]) {
    if (unit["name"] == name) return &unit;
  }
  return nullptr;
}

TEST(DiscoverFlightsTest, FindsNestedFlightsSortedAndSkipsHiddenAndOutput) {
  TempDir dir;
  MakeTinyFlight(dir.File("root/b_flight"), 1);
  MakeTinyFlight(dir.File("root/2024/a_flight"), 1);
  MakeTinyFlight(dir.File("root/.hidden/c_flight"), 1);
  MakeTinyFlight(dir.File("root/out/d_flight"), 1);
  fs::create_directories(dir.File("root/empty/deeper"));
  const std::vector<BatchFlight> flights = DiscoverFlights(dir.File("root"), dir.File("root/out"));
  ASSERT_EQ(flights.size(), 2u);
  EXPECT_EQ(flights[0].name, "2024/a_flight");
  EXPECT_EQ(flights[1].name, "b_flight");
  EXPECT_EQ(fs::path(flights[1].flight_dir), fs::absolute(dir.File("root/b_flight")));

  // The root itself may be the flight.
  const std::vector<BatchFlight> single = DiscoverFlights(dir.File("root/b_flight"));
  ASSERT_EQ(single.size(), 1u);
  EXPECT_EQ(single[0].name, "b_flight");
}

TEST(BatchTest, ContinuesPastAFailedFlightReportsItAndResumes) {
  TempDir dir;
  MakeFlight(dir.File("root/f1"));
  MakeFlight(dir.File("root/f2"));
  MakeFlight(dir.File("root/f3"));
  // Corrupt f2: a malformed calibration is fatal under any policy.
  WriteTextFile(dir.File("root/f2/calibration.json"), "{\"camera_model\": \"pinhole\", ");
  // f3 gets a bad GPS row, which the default policy skips with a warning.
  WriteTextFile(dir.File("root/f3/gps.csv"),
                testing::ReadTextFile(dir.File("root/f3/gps.csv")) + "9.0,nan,114.2,52.0,,\n");
  BatchOptions options = TestBatchOptions(dir.File("root"), dir.File("out"));
  options.jobs = 2;

  const BatchResult first = RunBatch(options);
  EXPECT_EQ(first.num_units, 3);
  EXPECT_EQ(first.num_ok, 2);
  EXPECT_EQ(first.num_failed, 1);
  EXPECT_EQ(first.num_reused, 0);
  EXPECT_EQ(first.exit_code, 1);
  const nlohmann::json report = ReadJsonFile(dir.File("out/batch_report.json"));
  EXPECT_EQ(report["num_failed"], 1);
  const nlohmann::json* failed = FindUnit(report, "f2");
  ASSERT_NE(failed, nullptr);
  EXPECT_EQ((*failed)["status"], "failed");
  EXPECT_EQ((*failed)["exit_code"], 1);
  EXPECT_NE((*failed)["error"].get<std::string>().find("calibration.json"), std::string::npos)
      << (*failed)["error"];
  EXPECT_TRUE(fs::exists((*failed)["log"].get<std::string>()));
  for (const char* name : {"f1", "f3"}) {
    const nlohmann::json* ok = FindUnit(report, name);
    ASSERT_NE(ok, nullptr);
    EXPECT_EQ((*ok)["status"], "ok");
    EXPECT_EQ((*ok)["reused"], false);
    EXPECT_TRUE(fs::exists(dir.File(std::string("out/") + name + "/report.json")));
    // Each unit's health at a glance: its input warnings, tracking gaps and tracked frames.
    EXPECT_EQ((*ok)["input_warnings"], std::string(name) == "f3" ? 1 : 0) << name;
    EXPECT_EQ((*ok)["tracking_gaps"], 0) << name;
    EXPECT_EQ((*ok)["frames_tracked"], (*ok)["num_frames"]) << name;
  }
  EXPECT_EQ(report["num_with_input_warnings"], 1);
  EXPECT_EQ(report["num_with_tracking_gaps"], 0);
  // summary.md ends with the units to look at: the failed one and the one with a warning.
  const std::string summary = testing::ReadTextFile(dir.File("out/summary.md"));
  const std::string attention = summary.substr(summary.find("## Flights to look at"));
  EXPECT_NE(attention.find("- `f2`: **failed**: "), std::string::npos) << attention;
  EXPECT_NE(attention.find("calibration.json"), std::string::npos) << attention;
  EXPECT_NE(attention.find("- `f3`: 1 input warning(s), 0 tracking gap(s) ("), std::string::npos)
      << attention;
  EXPECT_EQ(attention.find("`f1`"), std::string::npos) << attention;

  // A rerun skips the finished flights and retries the failed one.
  const BatchResult second = RunBatch(options);
  EXPECT_EQ(second.num_reused, 2);
  EXPECT_EQ(second.num_failed, 1);

  // Repaired, the failed flight runs and nothing else does.
  MakeFlight(dir.File("root/f2"));
  const auto f1_report_time = fs::last_write_time(dir.File("out/f1/report.json"));
  const BatchResult third = RunBatch(options);
  EXPECT_EQ(third.num_ok, 3);
  EXPECT_EQ(third.num_reused, 2);
  EXPECT_EQ(third.exit_code, 0);
  EXPECT_EQ(testing::ReadTextFile(dir.File("out/summary.md")).find("**failed**"),
            std::string::npos);
  EXPECT_EQ(fs::last_write_time(dir.File("out/f1/report.json")), f1_report_time);

  // A changed configuration makes every flight unfinished again.
  options.config.input.keep_color = !options.config.input.keep_color;
  const BatchResult fourth = RunBatch(options);
  EXPECT_EQ(fourth.num_reused, 0);
  EXPECT_EQ(fourth.num_ok, 3);
}

TEST(BatchTest, AblationRunsTheBaselineIntoItsOwnDirectory) {
  TempDir dir;
  MakeFlight(dir.File("root/f1"));
  BatchOptions options = TestBatchOptions(dir.File("root"), dir.File("out"));
  options.ablation = true;
  const BatchResult result = RunBatch(options);
  EXPECT_EQ(result.num_units, 2);
  EXPECT_EQ(result.num_ok, 2);
  const nlohmann::json report = ReadJsonFile(dir.File("out/f1/lambda0/report.json"));
  EXPECT_EQ(report["method"], "lambda0");
  EXPECT_EQ(ReadJsonFile(dir.File("out/f1/report.json"))["method"], "ours");
}

TEST(BatchTest, MergeReportsAUnitKilledBeforeItRecordedAStatus) {
  TempDir dir;
  MakeFlight(dir.File("root/f1"));
  BatchOptions options = TestBatchOptions(dir.File("root"), dir.File("out"));
  ASSERT_EQ(RunBatch(options).exit_code, 0);
  // As if a Slurm task had been killed mid-way: its report is gone, no status was written.
  fs::remove(dir.File("out/f1/report.json"));
  fs::remove(dir.File("out/f1/.pavemap/run_status.json"));
  const BatchResult merged = RunBatchMerge(dir.File("out"));
  EXPECT_EQ(merged.num_failed, 1);
  const nlohmann::json report = ReadJsonFile(dir.File("out/batch_report.json"));
  EXPECT_NE(report["units"][0]["error"].get<std::string>().find("killed"), std::string::npos);
}

TEST(BatchTest, BadOptionsAreInputErrors) {
  TempDir dir;
  BatchOptions options = TestBatchOptions(dir.File("missing"), dir.File("out"));
  EXPECT_THROW(RunBatch(options), InputError);
  fs::create_directories(dir.File("empty"));
  options.root_dir = dir.File("empty");
  EXPECT_THROW(RunBatch(options), InputError);
  options.jobs = 0;
  EXPECT_THROW(options.Check(), InputError);
}

}  // namespace
}  // namespace pavemap
