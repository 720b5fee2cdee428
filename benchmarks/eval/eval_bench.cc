// Evaluating a 26 000-frame trajectory (30 Hz, ~14.4 min, the size of the paper's four
// datasets together) against 10 Hz GPS: in memory (association, Umeyama, ATE, RDE), and the
// whole `pavemap evaluate` run from files to files (TUM + gps.csv in; metrics.json, CSVs,
// tables out; no plots).

#include <benchmark/benchmark.h>

#include <filesystem>
#include <random>

#include "eval/evaluate.h"
#include "eval/trajectory_metrics.h"
#include "eval/synthetic_trajectories.h"
#include "geo/enu.h"
#include "geo/gps_log.h"
#include "io/trajectory_io.h"

namespace pavemap {
namespace {

constexpr int kFrames = 26000;
constexpr double kFrameRateHz = 30.0;

struct Data {
  std::vector<StampedPose> estimate;
  ReferenceTrajectory gps;
};

const Data& GetData() {
  static const Data data = [] {
    Data d;
    const std::vector<StampedPose> truth =
        testing::MakeFlight((kFrames - 1) / kFrameRateHz, kFrameRateHz);
    d.estimate = truth;
    // Slight drift so the metrics are not degenerate.
    for (size_t k = 0; k < d.estimate.size(); ++k) {
      d.estimate[k].pose.translation += Eigen::Vector3d(1e-5 * k, -2e-5 * k, 1e-5 * k);
    }
    d.gps.poses = testing::GpsLike(truth, 3, 1.0, 1.5, 5);
    d.gps.is_enu = true;
    d.gps.source = "gps";
    return d;
  }();
  return data;
}

void BM_EvaluateEstimateInMemory(benchmark::State& state) {
  const Data& data = GetData();
  EvalOptions options;
  for (auto _ : state) {
    const EstimateEvaluation e = EvaluateEstimate(data.estimate, "est", "est", data.gps, options);
    benchmark::DoNotOptimize(e.ate_horizontal.rmse);
  }
  state.counters["frames"] = static_cast<double>(data.estimate.size());
  state.counters["gps_samples"] = static_cast<double>(data.gps.poses.size());
}
BENCHMARK(BM_EvaluateEstimateInMemory)->Unit(benchmark::kMillisecond);

void BM_RunEvaluateFilesToFiles(benchmark::State& state) {
  const Data& data = GetData();
  const std::string dir =
      (std::filesystem::temp_directory_path() / "pavemap_eval_bench").string();
  std::filesystem::create_directories(dir);
  WriteTumTrajectory(dir + "/trajectory.tum", data.estimate);
  const EnuConverter converter(GeodeticPoint{22.3364, 114.2655, 50.0});
  std::vector<GpsFix> fixes;
  for (const StampedPose& p : data.gps.poses) {
    const GeodeticPoint g = converter.ToGeodetic(p.pose.translation);
    GpsFix fix;
    fix.timestamp_s = p.timestamp_s;
    fix.latitude_deg = g.latitude_deg;
    fix.longitude_deg = g.longitude_deg;
    fix.altitude_m = g.altitude_m;
    fix.horizontal_sigma_m = 1.0;
    fix.vertical_sigma_m = 1.5;
    fixes.push_back(fix);
  }
  WriteGpsCsv(dir + "/gps.csv", fixes);
  EvaluateOptions options;
  options.estimates = {{"ours", dir + "/trajectory.tum", ""}};
  options.reference_path = dir + "/gps.csv";
  options.output_dir = dir + "/eval";
  options.plots = false;
  for (auto _ : state) {
    const FlightEvaluation e = RunEvaluate(options);
    benchmark::DoNotOptimize(e.estimates.front().ate_horizontal.rmse);
  }
  state.counters["frames"] = static_cast<double>(data.estimate.size());
  state.counters["gps_samples"] = static_cast<double>(fixes.size());
  std::filesystem::remove_all(dir);
}
BENCHMARK(BM_RunEvaluateFilesToFiles)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace pavemap

BENCHMARK_MAIN();
