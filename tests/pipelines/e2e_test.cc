// End to end: `pavemap batch` over three short synthetic flights, one of them corrupted.

#include <gtest/gtest.h>

#include <filesystem>
#include <nlohmann/json.hpp>

#include "io/json_file.h"
#include "pipelines/batch.h"
#include "pipelines/pipeline_test_util.h"
#include "support/test_support.h"

namespace pavemap {
namespace {
namespace fs = std::filesystem;
using testing::ReadTextFile;
using testing::TempDir;

TEST(BatchEndToEndTest, CorruptedFlightFailsAloneAndARerunSkipsEverything) {
  TempDir dir;
  testing::CopyTree(testing::SyntheticTestFlight(21, 1.0), dir.File("root/flight_a"));
  testing::CopyTree(testing::SyntheticTestFlight(22, 1.0), dir.File("root/flight_c"));
  testing::CopyTree(testing::SyntheticTestFlight(23, 1.0), dir.File("root/flight_b"));
  // flight_b: truncated frame list row (a malformed CSV is fatal under any policy).
  testing::WriteTextFile(dir.File("root/flight_b/frames.csv"),
                         "timestamp_s,left,right\n0.0,left/000000.png\n");

  BatchOptions options;
  options.root_dir = dir.File("root");
  options.output_dir = dir.File("out");
  options.jobs = 2;
  options.threads_per_flight = 1;
  options.pavemap_binary = testing::PavemapBinary();
  const BatchResult first = RunBatch(options);
  EXPECT_EQ(first.num_ok, 2);
  EXPECT_EQ(first.num_failed, 1);
  EXPECT_EQ(first.exit_code, 1);

  const nlohmann::json report = ReadJsonFile(dir.File("out/batch_report.json"));
  bool reported = false;
  for (const nlohmann::json& unit : report["units"]) {
    if (unit["name"] == "flight_b") {
      reported = true;
      EXPECT_EQ(unit["status"], "failed");
      EXPECT_NE(unit["error"].get<std::string>().find("frames.csv"), std::string::npos)
          << unit["error"];
    } else {
      EXPECT_EQ(unit["status"], "ok") << unit["name"];
    }
  }
  EXPECT_TRUE(reported);

  // The summary's tables: both good flights, the paper's Total row, not the failed one,
  // which its last section lists among the flights to look at.
  const std::string summary = ReadTextFile(dir.File("out/summary.md"));
  const size_t attention = summary.find("## Flights to look at");
  ASSERT_NE(attention, std::string::npos) << summary;
  const std::string tables = summary.substr(0, attention);
  EXPECT_NE(tables.find("flight_a"), std::string::npos) << summary;
  EXPECT_NE(tables.find("flight_c"), std::string::npos);
  EXPECT_EQ(tables.find("flight_b"), std::string::npos);
  EXPECT_NE(tables.find("Total"), std::string::npos);
  EXPECT_NE(summary.find("- `flight_b`: **failed**: ", attention), std::string::npos) << summary;
  for (const char* file : {"out/summary.csv", "out/summary.tex", "out/summary_rde.csv"}) {
    EXPECT_TRUE(fs::exists(dir.File(file))) << file;
  }
  for (const char* flight : {"flight_a", "flight_c"}) {
    for (const char* file : {"trajectory.tum", "map.ply", "eval/metrics.json", "report.json"}) {
      EXPECT_TRUE(fs::exists(dir.File(std::string("out/") + flight + "/" + file))) << file;
    }
  }

  // The rerun runs nothing that finished and gives the same tables.
  const auto time_a = fs::last_write_time(dir.File("out/flight_a/report.json"));
  const BatchResult second = RunBatch(options);
  EXPECT_EQ(second.num_reused, 2);
  EXPECT_EQ(second.num_failed, 1);
  EXPECT_EQ(fs::last_write_time(dir.File("out/flight_a/report.json")), time_a);
  EXPECT_EQ(ReadTextFile(dir.File("out/summary.md")), summary);
}

}  // namespace
}  // namespace pavemap
