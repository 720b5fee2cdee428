// RunEvaluate and RunMergeEvaluations end to end on small synthetic flights with a gps.csv.

#include "eval/evaluate.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <nlohmann/json.hpp>

#include "core/error.h"
#include "geo/enu.h"
#include "geo/gps_log.h"
#include "io/csv.h"
#include "io/json_file.h"
#include "io/trajectory_io.h"
#include "support/test_support.h"
#include "synthetic_trajectories.h"

namespace pavemap {
namespace {

const GeodeticPoint kOrigin{22.3364, 114.2655, 50.0};

// A flight directory with gps.csv (10 Hz, noisy) of a 60 s truth, plus two estimates: "good"
// (the truth in a rotated odometry frame) and "drifting" (plus a growing horizontal drift).
struct SyntheticFlight {
  std::string dir;
  std::string gps_path;
  std::string good_path;
  std::string drifting_path;
};

SyntheticFlight MakeFlightDir(const std::string& root, const std::string& name, unsigned seed) {
  SyntheticFlight flight;
  flight.dir = root + "/" + name;
  std::filesystem::create_directories(flight.dir);
  const std::vector<StampedPose> truth = testing::MakeFlight(60.0, 30.0);
  const std::vector<StampedPose> gps_enu = testing::GpsLike(truth, 3, 0.5, 0.8, seed);
  const EnuConverter converter(kOrigin);
  std::vector<GpsFix> fixes;
  for (const StampedPose& p : gps_enu) {
    const GeodeticPoint g = converter.ToGeodetic(p.pose.translation);
    GpsFix fix;
    fix.timestamp_s = p.timestamp_s;
    fix.latitude_deg = g.latitude_deg;
    fix.longitude_deg = g.longitude_deg;
    fix.altitude_m = g.altitude_m;
    fix.horizontal_sigma_m = 0.5;
    fix.vertical_sigma_m = 0.8;
    fixes.push_back(fix);
  }
  flight.gps_path = flight.dir + "/gps.csv";
  WriteGpsCsv(flight.gps_path, fixes);
  // Odometry frame: the first pose of the truth is the identity.
  const Rigid3d world_from_enu = truth.front().pose.Inverse();
  std::vector<StampedPose> good = truth;
  for (StampedPose& p : good) p.pose = world_from_enu * p.pose;
  std::vector<StampedPose> drifting = good;
  for (size_t k = 0; k < drifting.size(); ++k) {
    drifting[k].pose.translation += world_from_enu.rotation * Eigen::Vector3d(0.0, 0.02 * k / 30.0, 0.0);
  }
  flight.good_path = flight.dir + "/good.tum";
  flight.drifting_path = flight.dir + "/drifting.tum";
  WriteTumTrajectory(flight.good_path, good);
  WriteTumTrajectory(flight.drifting_path, drifting);
  return flight;
}

EvaluateOptions OptionsFor(const SyntheticFlight& flight, const std::string& output) {
  EvaluateOptions options;
  options.estimates = {{"good", flight.good_path, ""}, {"drifting", flight.drifting_path, ""}};
  options.reference_path = flight.gps_path;
  options.output_dir = output;
  options.eval.enu_origin = {kOrigin.latitude_deg, kOrigin.longitude_deg, kOrigin.altitude_m};
  options.plots = false;
  return options;
}

TEST(EvaluateTest, WritesMetricsCsvsAndTables) {
  testing::TempDir temp;
  const SyntheticFlight flight = MakeFlightDir(temp.path(), "flight_a", 1);
  const std::string out = temp.File("eval");
  const FlightEvaluation evaluation = RunEvaluate(OptionsFor(flight, out));
  EXPECT_EQ(evaluation.flight_name, "flight_a");
  ASSERT_EQ(evaluation.estimates.size(), 2u);
  const EstimateEvaluation& good = evaluation.estimates[0];
  EXPECT_EQ(good.num_used, 601);
  // GPS noise σ = 0.5 m per horizontal axis: ATE horizontal RMSE ≈ 0.5·√2.
  EXPECT_NEAR(good.ate_horizontal.rmse, 0.5 * std::sqrt(2.0), 0.08);
  EXPECT_GT(evaluation.estimates[1].ate_horizontal.rmse, good.ate_horizontal.rmse);
  EXPECT_FALSE(good.has_rpe);

  for (const char* file : {"metrics.json", "ate.csv", "rde.csv", "rpe.csv", "tables.md",
                           "table_ate_horizontal.md", "table_ate_horizontal.csv",
                           "table_ate_horizontal.tex", "table_rde.tex"}) {
    EXPECT_TRUE(std::filesystem::exists(out + "/" + file)) << file;
  }
  EXPECT_FALSE(std::filesystem::exists(out + "/table_rpe_translation.md"));  // GPS: no RPE
  const nlohmann::json metrics = ReadJsonFile(out + "/metrics.json");
  EXPECT_EQ(metrics["flight"], "flight_a");
  EXPECT_EQ(metrics["reference"]["kind"], "gps");
  EXPECT_NEAR(metrics["reference"]["enu_origin"]["latitude_deg"].get<double>(),
              kOrigin.latitude_deg, 1e-12);
  EXPECT_EQ(metrics["estimates"][0]["association"]["used"], 601);
  EXPECT_NEAR(metrics["estimates"][0]["metrics"]["ate_horizontal"]["rmse"].get<double>(),
              good.ate_horizontal.rmse, 1e-12);
  EXPECT_EQ(metrics["estimates"][0]["metrics"]["ate_horizontal"]["unit"], "m");
  EXPECT_FALSE(metrics["estimates"][0]["metrics"].contains("rpe_translation"));
  const CsvTable ate = ReadCsv(out + "/ate.csv");
  EXPECT_EQ(ate.num_rows(), 2 * 601);
  EXPECT_NEAR(ate.GetDouble(0, "ate_horizontal_m"), good.ate_horizontal_m[0], 1e-9);
  const std::string markdown = testing::ReadTextFile(out + "/table_ate_horizontal.md");
  EXPECT_NE(markdown.find("| flight_a |"), std::string::npos) << markdown;
  EXPECT_NE(markdown.find("drifting Mean (m)"), std::string::npos) << markdown;
}

TEST(EvaluateTest, MergeBuildsOneTableWithTotalAndPooledRows) {
  testing::TempDir temp;
  std::vector<FlightEvaluation> runs;
  std::vector<std::string> dirs;
  for (int i = 0; i < 2; ++i) {
    const SyntheticFlight flight = MakeFlightDir(temp.path(), "flight_" + std::to_string(i), 10 + i);
    dirs.push_back(temp.File("eval_" + std::to_string(i)));
    runs.push_back(RunEvaluate(OptionsFor(flight, dirs.back())));
  }
  MergeOptions merge;
  merge.input_dirs = dirs;
  merge.output_dir = temp.File("merged");
  RunMergeEvaluations(merge);
  const nlohmann::json merged = ReadJsonFile(merge.output_dir + "/merged.json");
  const nlohmann::json& good = merged["tables"]["ate_horizontal"]["good"];
  const double expected_total =
      0.5 * (runs[0].estimates[0].ate_horizontal.mean + runs[1].estimates[0].ate_horizontal.mean);
  EXPECT_NEAR(good["total_mean_of_flights"]["mean"].get<double>(), expected_total, 1e-9);
  std::vector<double> all = runs[0].estimates[0].ate_horizontal_m;
  all.insert(all.end(), runs[1].estimates[0].ate_horizontal_m.begin(),
             runs[1].estimates[0].ate_horizontal_m.end());
  EXPECT_NEAR(good["pooled"]["median"].get<double>(), ComputeStatistics(all).median, 1e-9);
  EXPECT_EQ(good["pooled"]["count"], 1202);
  const std::string markdown = testing::ReadTextFile(merge.output_dir + "/table_rde.md");
  EXPECT_NE(markdown.find("| flight_0 |"), std::string::npos);
  EXPECT_NE(markdown.find("| flight_1 |"), std::string::npos);
  EXPECT_NE(markdown.find("| Total |"), std::string::npos);
  // The same flight twice is an error, not a silently doubled row.
  merge.input_dirs = {dirs[0], dirs[0]};
  EXPECT_THROW(RunMergeEvaluations(merge), InputError);
  merge.input_dirs = {temp.File("nothing_here")};
  EXPECT_THROW(RunMergeEvaluations(merge), InputError);
}

TEST(EvaluateTest, BadOptionsAndInputsAreInputErrors) {
  testing::TempDir temp;
  const SyntheticFlight flight = MakeFlightDir(temp.path(), "f", 2);
  EvaluateOptions options = OptionsFor(flight, temp.File("out"));
  options.estimates.push_back({"good", flight.good_path, ""});
  EXPECT_THROW(RunEvaluate(options), InputError);  // duplicate name
  options = OptionsFor(flight, temp.File("out"));
  options.estimates = {{"x", temp.File("missing.tum"), ""}};
  EXPECT_THROW(RunEvaluate(options), InputError);
  // An estimate that ends before the GPS starts.
  std::vector<StampedPose> early = ReadTumTrajectory(flight.good_path);
  for (StampedPose& p : early) p.timestamp_s -= 1000.0;
  WriteTumTrajectory(temp.File("early.tum"), early);
  options.estimates = {{"early", temp.File("early.tum"), ""}};
  try {
    RunEvaluate(options);
    FAIL();
  } catch (const InputError& error) {
    EXPECT_NE(std::string(error.what()).find("no time overlap"), std::string::npos);
  }
  // A NaN row in gps.csv names the file and line.
  testing::WriteTextFile(temp.File("bad_gps.csv"),
                         "timestamp_s,latitude_deg,longitude_deg,altitude_m\n"
                         "0.0,22.3,114.2,50\n0.1,nan,114.2,50\n");
  options = OptionsFor(flight, temp.File("out"));
  options.reference_path = temp.File("bad_gps.csv");
  try {
    RunEvaluate(options);
    FAIL();
  } catch (const InputError& error) {
    EXPECT_NE(std::string(error.what()).find("bad_gps.csv:3"), std::string::npos)
        << error.what();
  }
}

TEST(EvaluateTest, OptionsJsonRoundTripAndStrictKeys) {
  EvalOptions options;
  options.alignment = AlignmentType::kSim3;
  options.rde_delta = 5.0;
  options.rde_delta_unit = DeltaUnit::kMeters;
  options.lever_arm_m = Eigen::Vector3d(0.1, -0.2, 0.3);
  options.enu_origin = {22.0, 114.0, 10.0};
  const nlohmann::json j = EvalOptionsToJson(options);
  EvalOptions back;
  EvalOptionsFromJson(j, "test", &back);
  EXPECT_EQ(back.alignment, AlignmentType::kSim3);
  EXPECT_EQ(back.rde_delta_unit, DeltaUnit::kMeters);
  EXPECT_EQ(back.lever_arm_m, options.lever_arm_m);
  EXPECT_EQ(back.enu_origin, options.enu_origin);
  EXPECT_EQ(nlohmann::json(EvalOptionsToJson(back)), j);
  nlohmann::json unknown = j;
  unknown["max_gap"] = 1.0;
  try {
    EvalOptionsFromJson(unknown, "config.json: section 'evaluation'", &back);
    FAIL();
  } catch (const InputError& error) {
    EXPECT_NE(std::string(error.what()).find("max_gap"), std::string::npos);
  }
  nlohmann::json bad = j;
  bad["alignment"] = "affine";
  EXPECT_THROW(EvalOptionsFromJson(bad, "test", &back), InputError);
}

}  // namespace
}  // namespace pavemap

namespace pavemap {
namespace {

TEST(EvaluatePlotsTest, WritesPngAndPdfWhenMatplotlibExists) {
  testing::TempDir temp;
  const SyntheticFlight flight = MakeFlightDir(temp.path(), "f", 4);
  const std::string out = temp.File("eval");
  RunEvaluate(OptionsFor(flight, out));
  std::string message;
  if (!RunEvaluationPlots(out, &message)) {
    if (message.find("not found") != std::string::npos) GTEST_SKIP() << message;
    FAIL() << message;
  }
  for (const char* name : {"trajectory_xy", "z_vs_time", "error_vs_time"}) {
    for (const char* extension : {".png", ".pdf"}) {
      const std::string path = out + "/plots/" + name + extension;
      ASSERT_TRUE(std::filesystem::exists(path)) << path;
      EXPECT_GT(std::filesystem::file_size(path), 1000u) << path;
      // Readable like the evaluation's other outputs (the umask's mode, not mkstemp's 0600).
      EXPECT_EQ(std::filesystem::status(path).permissions(),
                std::filesystem::status(out + "/metrics.json").permissions())
          << path;
    }
  }
}

void WriteExecutable(const std::string& path, const std::string& text) {
  testing::WriteTextFile(path, text);
  std::filesystem::permissions(path, std::filesystem::perms::owner_all);
}

// The plot script is run by the first interpreter that can: exit 3 (no matplotlib), 126
// (cannot be executed) or 127 (no such interpreter) passes to the next; other failures are
// reported with the log.
TEST(EvaluatePlotsTest, TriesTheNextInterpreterOnlyWhenMatplotlibOrPythonIsMissing) {
  testing::TempDir temp;
  const std::string eval_dir = temp.File("eval");
  std::filesystem::create_directories(eval_dir);
  const std::string scripts = temp.File("scripts");
  std::filesystem::create_directories(scripts);
  const std::string script = scripts + "/plot_evaluation.py";
  const testing::ScopedEnv scripts_env("PAVEMAP_SCRIPTS_DIR", scripts);
  // A fake first interpreter that has no matplotlib: the next one (python3) runs the script.
  const std::string no_matplotlib = temp.File("python_without_matplotlib");
  WriteExecutable(no_matplotlib, "#!/bin/sh\nexit 3\n");
  std::string message;
  {
    const testing::ScopedEnv python_env("PAVEMAP_PYTHON", no_matplotlib);
    WriteExecutable(script,
                    "import os, sys\nos.makedirs(os.path.join(sys.argv[1], 'plots'))\n");
    ASSERT_TRUE(RunEvaluationPlots(eval_dir, &message)) << message;
    EXPECT_TRUE(std::filesystem::is_directory(eval_dir + "/plots"));
    EXPECT_FALSE(std::filesystem::exists(eval_dir + "/plots.log"));
  }
  {
    // An interpreter that cannot be executed passes on too.
    const std::string not_executable = temp.File("python_not_executable");
    testing::WriteTextFile(not_executable, "#!/bin/sh\nexit 0\n");
    std::filesystem::permissions(not_executable, std::filesystem::perms::owner_read |
                                                     std::filesystem::perms::owner_write);
    const testing::ScopedEnv python_env("PAVEMAP_PYTHON", not_executable);
    std::filesystem::remove_all(eval_dir + "/plots");
    ASSERT_TRUE(RunEvaluationPlots(eval_dir, &message)) << message;
    EXPECT_TRUE(std::filesystem::is_directory(eval_dir + "/plots"));
  }
  {
    // So does a missing one; a script that fails is reported, with its log.
    const testing::ScopedEnv python_env("PAVEMAP_PYTHON", temp.File("no_such_python"));
    WriteExecutable(script, "import sys\nprint('broken input', file=sys.stderr)\nsys.exit(1)\n");
    EXPECT_FALSE(RunEvaluationPlots(eval_dir, &message));
    EXPECT_NE(message.find("plot script failed"), std::string::npos) << message;
    EXPECT_TRUE(std::filesystem::exists(eval_dir + "/plots.log"));
  }
  {
    // Every interpreter without matplotlib: the message says what to install, no log left.
    WriteExecutable(script, "import sys\nsys.exit(3)\n");
    EXPECT_FALSE(RunEvaluationPlots(eval_dir, &message));
    EXPECT_NE(message.find("matplotlib not found"), std::string::npos) << message;
    EXPECT_FALSE(std::filesystem::exists(eval_dir + "/plots.log"));
  }
}

}  // namespace
}  // namespace pavemap

namespace pavemap {
namespace {

TEST(EvaluateTest, SameInputGivesByteIdenticalOutputs) {
  testing::TempDir temp;
  const SyntheticFlight flight = MakeFlightDir(temp.path(), "f", 6);
  RunEvaluate(OptionsFor(flight, temp.File("run1")));
  RunEvaluate(OptionsFor(flight, temp.File("run2")));
  for (const char* file : {"metrics.json", "ate.csv", "rde.csv", "table_ate_horizontal.tex",
                           "table_rde.csv", "tables.md"}) {
    EXPECT_EQ(testing::ReadTextFile(temp.File(std::string("run1/") + file)),
              testing::ReadTextFile(temp.File(std::string("run2/") + file)))
        << file;
  }
}

}  // namespace
}  // namespace pavemap
