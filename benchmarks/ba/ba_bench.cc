// Full normal-constrained BA on synthetic planar flights of growing length (the world of
// tests/ba/synthetic_ba_world.h: 3 m height, 5 cm baseline, 0.3 m between keyframes,
// 0.5-px noise, 0.5°/3 cm perturbations). BM_FullBa: one keyframe problem per size (segments
// off: the scaling of one Ceres solve); BM_FullBaSegmented: the default options, which solve
// from ba.segment_min_keyframes keyframes on in overlapping segments. Counters give the
// problem size, the Ceres iterations, the segments and the largest keyframe centre error
// against the truth. BM_FullBaCeresThreads runs the non-deterministic configuration
// (Ceres on `threads` threads) and reports how far its poses end from the deterministic
// single-thread solution.

#include <benchmark/benchmark.h>

#include <algorithm>
#include <map>

#include "ba/bundle_adjuster.h"
#include "core/timer.h"
#include "ba/synthetic_ba_world.h"  // tests/ba/

namespace pavemap {
namespace {

const testing::SyntheticBaWorld& World(int num_keyframes) {
  static std::map<int, testing::SyntheticBaWorld> worlds;
  auto it = worlds.find(num_keyframes);
  if (it == worlds.end()) {
    testing::SyntheticBaWorldOptions options;
    options.num_keyframes = num_keyframes;
    options.seed = 17;
    it = worlds.emplace(num_keyframes, testing::MakeSyntheticBaWorld(options)).first;
  }
  return it->second;
}

void SetCounters(benchmark::State& state, const BaSummary& summary) {
  state.counters["keyframes"] = summary.num_keyframes;
  state.counters["landmarks"] = summary.num_landmarks;
  state.counters["residuals"] = summary.num_stereo_residuals + summary.num_mono_residuals +
                                summary.num_normal_residuals;
  state.counters["iterations"] = summary.num_iterations;
  state.counters["outliers"] = summary.num_outliers_removed;
  state.counters["solve_s"] = summary.first_solve.time_s + summary.second_solve.time_s;
  state.counters["segments"] = summary.num_segments;
}

double MaxCenterError(const SparseMap& map, const SparseMap& truth) {
  double error = 0.0;
  for (size_t i = 0; i < map.frames.size(); ++i) {
    error = std::max(error, (map.frames[i].cam_from_world.Inverse().translation -
                             truth.frames[i].cam_from_world.Inverse().translation).norm());
  }
  return error;
}

void RunFullBa(benchmark::State& state, const BaOptions& options) {
  const testing::SyntheticBaWorld& world = World(static_cast<int>(state.range(0)));
  const BundleAdjuster adjuster(options);
  BaSummary summary;
  double max_center_error_m = 0.0;
  for (auto _ : state) {
    state.PauseTiming();
    SparseMap map = world.map;
    state.ResumeTiming();
    summary = adjuster.Solve(BaProblemConfig::AllKeyframes(map), &map);
    benchmark::DoNotOptimize(map.frames.data());
    state.PauseTiming();
    max_center_error_m = MaxCenterError(map, world.truth);
    state.ResumeTiming();
  }
  SetCounters(state, summary);
  state.counters["max_center_error_m"] = max_center_error_m;
}

void BM_FullBa(benchmark::State& state) {
  BaOptions options;
  options.refine_non_keyframes = false;  // keyframes only: the scaling of the BA itself
  options.segment_min_keyframes = 0;     // one problem, whatever its size
  RunFullBa(state, options);
}
BENCHMARK(BM_FullBa)->Arg(100)->Arg(400)->Arg(1600)->Iterations(1)->Unit(benchmark::kSecond)->UseRealTime();

void BM_FullBaSegmented(benchmark::State& state) {
  BaOptions options;
  options.refine_non_keyframes = false;
  RunFullBa(state, options);
}
BENCHMARK(BM_FullBaSegmented)->Arg(400)->Arg(1600)->Arg(3200)->Iterations(1)->Unit(benchmark::kSecond)->UseRealTime();

// The optimum itself: one problem (range 1 = 0) or the segments (1), solved to tight
// tolerances. This world starts every keyframe at the truth plus independent noise (no drift),
// and its straight 5 cm-baseline corridor leaves a weak yaw mode; the default tolerances
// stop the one solve near that drift-free start, so its error against the truth is not the
// accuracy of its optimum.
void BM_FullBaConverged(benchmark::State& state) {
  BaOptions options;
  options.refine_non_keyframes = false;
  if (state.range(1) == 0) options.segment_min_keyframes = 0;
  options.function_tolerance = 1e-12;
  options.parameter_tolerance = 1e-12;
  options.gradient_tolerance = 1e-14;
  options.max_num_iterations = 300;
  RunFullBa(state, options);
}
BENCHMARK(BM_FullBaConverged)->Args({800, 0})->Args({800, 1})->Iterations(1)->Unit(benchmark::kSecond)->UseRealTime();

void BM_FullBaCeresThreads(benchmark::State& state) {
  const int num_keyframes = static_cast<int>(state.range(0));
  const int threads = static_cast<int>(state.range(1));
  const testing::SyntheticBaWorld& world = World(num_keyframes);
  BaOptions reference_options;
  reference_options.refine_non_keyframes = false;
  reference_options.segment_min_keyframes = 0;
  SparseMap reference = world.map;
  BundleAdjuster(reference_options).Solve(BaProblemConfig::AllKeyframes(reference), &reference);

  BaOptions options = reference_options;
  options.deterministic = false;
  options.num_threads = threads;
  const BundleAdjuster adjuster(options);
  BaSummary summary;
  double max_difference_m = 0.0;
  for (auto _ : state) {
    state.PauseTiming();
    SparseMap map = world.map;
    state.ResumeTiming();
    summary = adjuster.Solve(BaProblemConfig::AllKeyframes(map), &map);
    state.PauseTiming();
    for (size_t i = 0; i < map.frames.size(); ++i) {
      max_difference_m = std::max(
          max_difference_m, (map.frames[i].cam_from_world.translation -
                             reference.frames[i].cam_from_world.translation).cwiseAbs().maxCoeff());
    }
    state.ResumeTiming();
  }
  SetCounters(state, summary);
  state.counters["max_diff_vs_1thread_m"] = max_difference_m;
}
BENCHMARK(BM_FullBaCeresThreads)
    ->Args({400, 1})
    ->Args({400, 2})
    ->Iterations(1)
    ->Unit(benchmark::kSecond)
    ->UseRealTime();

}  // namespace
}  // namespace pavemap

BENCHMARK_MAIN();
