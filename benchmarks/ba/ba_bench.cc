// Full normal-constrained BA on synthetic planar flights of growing length (the world of
// tests/ba/synthetic_ba_world.h: 3 m height, 5 cm baseline, 0.3 m between keyframes,
// 0.5-px noise, 0.5°/3 cm perturbations). One solve per size; counters give the problem size
// and the Ceres iterations. BM_FullBaCeresThreads runs the non-deterministic configuration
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
}

void BM_FullBa(benchmark::State& state) {
  const testing::SyntheticBaWorld& world = World(static_cast<int>(state.range(0)));
  BaOptions options;
  options.refine_non_keyframes = false;  // keyframes only: the scaling of the BA itself
  const BundleAdjuster adjuster(options);
  BaSummary summary;
  for (auto _ : state) {
    state.PauseTiming();
    SparseMap map = world.map;
    state.ResumeTiming();
    summary = adjuster.Solve(BaProblemConfig::AllKeyframes(map), &map);
    benchmark::DoNotOptimize(map.frames.data());
  }
  SetCounters(state, summary);
}
BENCHMARK(BM_FullBa)->Arg(100)->Arg(400)->Arg(1600)->Iterations(1)->Unit(benchmark::kSecond)->UseRealTime();

void BM_FullBaCeresThreads(benchmark::State& state) {
  const int num_keyframes = static_cast<int>(state.range(0));
  const int threads = static_cast<int>(state.range(1));
  const testing::SyntheticBaWorld& world = World(num_keyframes);
  BaOptions reference_options;
  reference_options.refine_non_keyframes = false;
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
