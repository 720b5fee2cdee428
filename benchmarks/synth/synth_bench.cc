// Rendering rate of the synthetic flight renderer at 824x449 (results/synth.md).
//   synth_bench --benchmark_filter=Flight   stereo frames/s of a flight in steady state
//                                           (chunk building amortised as in a real run)

#include <benchmark/benchmark.h>

#include <sys/resource.h>

#include <opencv2/core.hpp>

#include "synth/synth.h"

namespace pavemap {
namespace {

// CPU seconds of all threads of the process so far: on a loaded machine the wall-clock rate
// says little, the CPU time per frame says what an idle machine would do.
double ProcessCpuSeconds() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  return usage.ru_utime.tv_sec + usage.ru_stime.tv_sec +
         1e-6 * (usage.ru_utime.tv_usec + usage.ru_stime.tv_usec);
}

SynthFlightOptions BenchFlight(double height_m, bool motion_blur) {
  SynthFlightOptions options;
  options.seed = 21;
  options.duration_s = 600.0;
  options.trajectory.height_m = height_m;
  if (motion_blur) options.camera.motion_blur_exposure_s = 0.008;
  return options;
}

// Frames of a flight in order, with all camera effects and the true disparity: what
// `pavemap synth` does per frame apart from PNG encoding.
void BM_FlightFrames(benchmark::State& state) {
  SynthWorld world(BenchFlight(static_cast<double>(state.range(0)), state.range(1) != 0));
  cv::Mat left, right, disparity;
  int i = 0;
  world.RenderFrame(i++, &left, &right, &disparity);  // the first chunks
  const double cpu_start = ProcessCpuSeconds();
  for (auto _ : state) {
    world.RenderFrame(i++, &left, &right, &disparity);
    benchmark::DoNotOptimize(left.data);
  }
  const double cpu_per_frame = (ProcessCpuSeconds() - cpu_start) / state.iterations();
  state.counters["stereo_frames_per_s"] =
      benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
  state.counters["cpu_ms_per_frame"] = 1e3 * cpu_per_frame;
  state.counters["threads"] = cv::getNumThreads();
}
BENCHMARK(BM_FlightFrames)
    ->Args({3, 0})
    ->Args({7, 0})
    ->Args({3, 1})
    ->ArgNames({"height_m", "blur"})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

// One ideal camera image (ray casting and texture lookup only), chunks cached.
void BM_RayCastImage(benchmark::State& state) {
  SynthWorld world(BenchFlight(3.0, false));
  const Rigid3d pose = world.WorldFromLeft(1.0);
  world.renderer().RenderIdeal(pose);
  const double cpu_start = ProcessCpuSeconds();
  for (auto _ : state) {
    IdealImage image = world.renderer().RenderIdeal(pose);
    benchmark::DoNotOptimize(image.radiance.data);
  }
  state.counters["cpu_ms_per_image"] = 1e3 * (ProcessCpuSeconds() - cpu_start) / state.iterations();
}
BENCHMARK(BM_RayCastImage)->Unit(benchmark::kMillisecond)->UseRealTime();

// Building one 2 m chunk of the detail rasters (texture, damage, shading).
void BM_BuildChunk(benchmark::State& state) {
  SynthFlightOptions options = BenchFlight(3.0, false);
  RoadScene scene(options.scene, 21, 0.0, 600.0);
  int64_t k = 0;
  const double cpu_start = ProcessCpuSeconds();
  for (auto _ : state) {
    benchmark::DoNotOptimize(scene.GetChunk(k++));
    scene.EvictOutside(k, k + 1);
  }
  state.counters["cpu_ms_per_chunk"] = 1e3 * (ProcessCpuSeconds() - cpu_start) / state.iterations();
}
BENCHMARK(BM_BuildChunk)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace
}  // namespace pavemap

BENCHMARK_MAIN();
