// End to end: `reconstruct` on a short synthetic flight, its stage cache, --from, and a run
// killed mid-way then restarted.

#include "pipelines/reconstruct.h"

#include <fcntl.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <gtest/gtest.h>

#include <chrono>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <sstream>
#include <thread>

#include "core/error.h"
#include "io/json_file.h"
#include "mapping/ply_map.h"
#include "pipelines/pipeline_test_util.h"
#include "support/test_support.h"

namespace pavemap {
namespace {
namespace fs = std::filesystem;
using testing::ReadTextFile;
using testing::TempDir;

// The outputs that must not depend on how the run got there (no paths, no timings inside).
const char* const kDeterministicOutputs[] = {"trajectory.tum",     "keyframes.tum",
                                             "trajectory_enu.tum", "map.ply",
                                             "eval/ate.csv",       "eval/rde.csv",
                                             "damage.csv",         "vo/map.bin"};

ReconstructOptions Options(const std::string& flight, const std::string& out) {
  ReconstructOptions options;
  options.flight_dir = flight;
  options.output_dir = out;
  options.num_threads = 1;
  return options;
}

double AteHorizontalMean(const std::string& metrics_path) {
  const nlohmann::json metrics = ReadJsonFile(metrics_path);
  return metrics.at("estimates").at(0).at("metrics").at("ate_horizontal").at("mean").get<double>();
}

class ReconstructTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    flight_ = new std::string(testing::SyntheticTestFlight(11, 1.5));
    reference_ = new TempDir;
    RunReconstruct(Options(*flight_, reference_->path()));
  }
  static void TearDownTestSuite() {
    delete reference_;
    delete flight_;
  }
  static std::string* flight_;
  static TempDir* reference_;
};
std::string* ReconstructTest::flight_ = nullptr;
TempDir* ReconstructTest::reference_ = nullptr;

TEST_F(ReconstructTest, WritesEveryOutputWithAccurateTrajectoryAndLoadableMap) {
  const std::string out = reference_->path();
  for (const char* file :
       {"config_used.json", "trajectory.tum", "keyframes.tum", "trajectory_enu.tum", "map.ply",
        "report.json", "enu_from_world.json", "damage.csv", "eval/metrics.json", "eval/ate.csv",
        "eval/tables.md", "eval_groundtruth/metrics.json"}) {
    EXPECT_TRUE(fs::exists(out + "/" + file)) << file;
  }
  const nlohmann::json report = ReadJsonFile(out + "/report.json");
  EXPECT_EQ(report["status"], "ok");
  EXPECT_EQ(report["num_frames"], 46);  // frames at i / 30 s for t in [0, 1.5]
  for (const char* stage : {"vo", "ba", "eval", "map", "plots"}) {
    ASSERT_TRUE(report["stages"].contains(stage)) << stage;
    EXPECT_EQ(report["stages"][stage]["ran"], true) << stage;
    EXPECT_GE(report["stages"][stage]["summary"]["wall_s"].get<double>(), 0.0);
  }
  EXPECT_EQ(report["stages"]["vo"]["summary"]["num_tracked"], 46);
  EXPECT_GT(report["peak_rss_mib"].get<double>(), 0.0);
  EXPECT_TRUE(report["tracking_gaps"].is_array());

  // The synthetic flight is easy: centimetres against the true poses, and the GPS ATE is
  // about the simulated GPS error (bias 0.7 m horizontal).
  EXPECT_LT(AteHorizontalMean(out + "/eval_groundtruth/metrics.json"), 0.05);
  EXPECT_LT(AteHorizontalMean(out + "/eval/metrics.json"), 1.5);

  std::vector<std::string> comments;
  const std::vector<MapPoint> points = ReadPlyMap(out + "/map.ply", &comments);
  EXPECT_GT(points.size(), 1000u);
  bool enu = false;
  for (const std::string& comment : comments) enu |= comment.find("ENU") != std::string::npos;
  EXPECT_TRUE(enu);
}

TEST_F(ReconstructTest, RerunSkipsFreshStagesAndFromRedoesTheRestIdentically) {
  TempDir copy;
  fs::remove_all(copy.path());
  fs::copy(reference_->path(), copy.path(), fs::copy_options::recursive);
  ReconstructOptions options = Options(*flight_, copy.path());
  RunReconstruct(options);
  nlohmann::json report = ReadJsonFile(copy.File("report.json"));
  for (const char* stage : {"vo", "ba", "eval", "map", "plots"}) {
    EXPECT_EQ(report["stages"][stage]["ran"], false) << stage;
  }

  options.cache.has_from = true;
  options.cache.from = Stage::kBa;
  RunReconstruct(options);
  report = ReadJsonFile(copy.File("report.json"));
  EXPECT_EQ(report["stages"]["vo"]["ran"], false);
  EXPECT_EQ(report["stages"]["ba"]["ran"], true);
  EXPECT_EQ(report["stages"]["map"]["ran"], true);
  for (const char* file : kDeterministicOutputs) {
    EXPECT_EQ(ReadTextFile(copy.File(file)), ReadTextFile(reference_->File(file))) << file;
  }

  // A changed option of one stage reruns that stage and the ones after it only.
  options.cache = StageCachePolicy{};
  options.config.evaluation.max_gap_s = 0.3;
  RunReconstruct(options);
  report = ReadJsonFile(copy.File("report.json"));
  EXPECT_EQ(report["stages"]["ba"]["ran"], false);
  EXPECT_EQ(report["stages"]["eval"]["ran"], true);
  EXPECT_EQ(report["stages"]["map"]["ran"], true);
}

TEST_F(ReconstructTest, KilledMidwayAndRestartedProducesTheSameOutputs) {
  TempDir out;
  const std::string command_line = testing::PavemapBinary();
  const pid_t pid = ::fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    const int null_fd = ::open("/dev/null", O_WRONLY);
    ::dup2(null_fd, 1);
    ::dup2(null_fd, 2);
    ::execl(command_line.c_str(), command_line.c_str(), "reconstruct", flight_->c_str(), "-o",
            out.path().c_str(), "--threads", "1", static_cast<char*>(nullptr));
    ::_exit(127);
  }
  // Kill it (SIGKILL: no cleanup) as soon as the VO stage is recorded, i.e. inside ba/eval/map.
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(120);
  bool killed = false;
  while (std::chrono::steady_clock::now() < deadline) {
    if (fs::exists(out.File(".pavemap/stages/vo.json"))) {
      killed = ::kill(pid, SIGKILL) == 0;
      break;
    }
    int status = 0;
    if (::waitpid(pid, &status, WNOHANG) == pid) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  int status = 0;
  ::waitpid(pid, &status, 0);
  if (killed && WIFSIGNALED(status)) {
    EXPECT_FALSE(fs::exists(out.File("report.json")));
    // No half-written result under a final name: temporaries are hidden dot-files.
    EXPECT_FALSE(fs::exists(out.File("map.ply")) && !fs::exists(out.File(".pavemap/stages/map.json")));
  }
  RunReconstruct(Options(*flight_, out.path()));
  const nlohmann::json report = ReadJsonFile(out.File("report.json"));
  EXPECT_EQ(report["status"], "ok");
  if (killed) {
    EXPECT_EQ(report["stages"]["vo"]["ran"], false);
  }
  for (const char* file : kDeterministicOutputs) {
    EXPECT_EQ(ReadTextFile(out.File(file)), ReadTextFile(reference_->File(file))) << file;
  }
}

// The map stage overlaps the keyframes' stereo with the fusion and finishes tiles on a worker
// thread when it has more than one thread; the map must not depend on that. Small tiles that
// retire after two keyframes make the short flight go through the worker path many times.
TEST_F(ReconstructTest, MapIsByteIdenticalWhateverTheThreadCount) {
  std::string map_ply, damage_csv;
  for (int threads : {1, 2}) {
    TempDir copy;
    fs::remove_all(copy.path());
    fs::copy(reference_->path(), copy.path(), fs::copy_options::recursive);
    ReconstructOptions options = Options(*flight_, copy.path());
    options.num_threads = threads;
    options.config.mapping.fusion.tile_size_m = 2.0;
    options.config.mapping.fusion.tile_retire_keyframes = 2;
    options.config.mapping.surface.window_size_m = 1.0;
    options.config.mapping.surface.smoothing_radius_m = 0.05;
    RunReconstruct(options);
    const nlohmann::json report = ReadJsonFile(copy.File("report.json"));
    EXPECT_EQ(report["stages"]["vo"]["ran"], false);
    EXPECT_EQ(report["stages"]["map"]["ran"], true);
    const nlohmann::json fuse = ReadJsonFile(copy.File("fuse_report.json"));
    EXPECT_GE(fuse["fusion"]["tiles_finished"].get<int>(), 4);
    EXPECT_GT(fuse["summary"]["num_points"].get<long>(), 1000);
    // The plots ran beside the map stage and were recorded after it.
    EXPECT_TRUE(report["stages"]["plots"]["summary"].contains("plot_wall_s"));
    if (threads == 1) {
      map_ply = ReadTextFile(copy.File("map.ply"));
      damage_csv = ReadTextFile(copy.File("damage.csv"));
    } else {
      EXPECT_TRUE(ReadTextFile(copy.File("map.ply")) == map_ply) << "map.ply differs";
      EXPECT_EQ(ReadTextFile(copy.File("damage.csv")), damage_csv);
    }
  }
}

// The GPS log is read before the VO: under strict a bad row stops the run with the file and
// line before any stage runs; under skip the skipped row and the log's gaps are in
// report.json's warnings, with their lines.
TEST_F(ReconstructTest, GpsProblemsAreFoundBeforeTheStagesAndReported) {
  TempDir dir;
  const std::string flight = dir.File("flight");
  testing::CopyTree(*flight_, flight);
  // The 10 Hz log without its fixes from 0.3 to 1.2 s (0.2 s on line 4, then 1.3 s on line 5:
  // a 1.1 s gap), and a bad row (line 6) in place of the 1.4 s fix.
  std::istringstream lines(ReadTextFile(flight + "/gps.csv"));
  std::string gps, line;
  for (int number = 1; std::getline(lines, line); ++number) {
    if (number >= 5 && number <= 14) continue;  // t = 0.3 ... 1.2 s
    if (number == 16) line = "1.4,nan,114.2655,52.7,0.728,1.265";
    gps += line + "\n";
  }
  testing::WriteTextFile(flight + "/gps.csv", gps);

  ReconstructOptions options = Options(flight, dir.File("out"));
  options.config.input.bad_gps_row_policy = BadInputPolicy::kStrict;
  try {
    RunReconstruct(options);
    FAIL() << "expected an InputError";
  } catch (const InputError& error) {
    EXPECT_NE(std::string(error.what()).find("gps.csv:6: column 'latitude_deg'"),
              std::string::npos)
        << error.what();
  }
  EXPECT_FALSE(fs::exists(dir.File("out/vo")));

  options.config.input.bad_gps_row_policy = BadInputPolicy::kSkip;
  RunReconstruct(options);
  const nlohmann::json warnings = ReadJsonFile(dir.File("out/report.json"))["warnings"];
  ASSERT_EQ(warnings.size(), 2u) << warnings.dump();
  EXPECT_EQ(warnings[0]["line"], 6);
  EXPECT_EQ(warnings[1]["file"], flight + "/gps.csv");
  EXPECT_EQ(warnings[1]["line"], 5);
  const std::string gap = warnings[1]["message"];
  EXPECT_NE(gap.find("GPS gap: no fix for 1.1 s after line 4"), std::string::npos) << gap;
}

}  // namespace
}  // namespace pavemap
