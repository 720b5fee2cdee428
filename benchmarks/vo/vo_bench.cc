// Per-frame cost of the VO (features + stereo + tracking + local mapping) on a rendered
// straight flight over a textured plane at 3 m, 2.5 m/s, 30 fps.

#include <benchmark/benchmark.h>

#include <algorithm>
#include <cstdio>
#include <memory>
#include <opencv2/imgcodecs.hpp>
#include <string>

#include "features/textured_plane_world.h"
#include "io/flight_reader.h"
#include "vo/stereo_odometry.h"

namespace pavemap {
namespace {

constexpr int kFrames = 60;

struct Flight {
  StereoRig rig;
  std::vector<VoFrameInput> frames;
};

const Flight& RenderedFlight() {
  static const Flight flight = [] {
    Flight f;
    testing::TexturedPlaneWorld world(f.rig, 5);
    const std::vector<Rigid3d> poses = testing::MakeStraightFlight(kFrames, 3.0, 2.5, 30.0, 5);
    for (int k = 0; k < kFrames; ++k) {
      VoFrameInput input;
      input.frame_index = k;
      input.timestamp_s = k / 30.0;
      world.Render(poses[k], &input.left_gray, &input.right_gray, 1.0, k);
      input.ground.valid = true;
      input.ground.normal_in_cam = testing::TexturedPlaneWorld::NormalInCam(poses[k]);
      f.frames.push_back(input);
    }
    return f;
  }();
  return flight;
}

void BM_TrackFlight(benchmark::State& state) {
  const Flight& flight = RenderedFlight();
  VoOptions options;
  options.normal_weight = static_cast<double>(state.range(0));
  std::vector<double> frontend;
  std::vector<double> frontend_cpu;
  for (auto _ : state) {
    StereoOdometry vo(flight.rig, options);
    for (const VoFrameInput& input : flight.frames) vo.Track(input);
    frontend.clear();
    frontend_cpu.clear();
    for (const VoFrameStats& stats : vo.report().frames) {
      frontend.push_back(stats.features_ms + stats.tracking_ms);
      frontend_cpu.push_back(stats.features_cpu_ms + stats.tracking_cpu_ms);
    }
  }
  std::sort(frontend.begin(), frontend.end());
  std::sort(frontend_cpu.begin(), frontend_cpu.end());
  state.counters["frames"] = kFrames;
  // Features + stereo + tracking per frame (no local mapping): wall and process CPU.
  state.counters["median_frontend_ms"] = frontend[frontend.size() / 2];
  state.counters["median_frontend_cpu_ms"] = frontend_cpu[frontend_cpu.size() / 2];
  state.counters["ms_per_frame"] =
      benchmark::Counter(kFrames, benchmark::Counter::kIsIterationInvariantRate |
                                      benchmark::Counter::kInvert);
}
BENCHMARK(BM_TrackFlight)->Arg(0)->Arg(2000)->Unit(benchmark::kMillisecond)->Iterations(1);

// The front end of one frame (ORB on both images + stereo matching), as RunVo's prefetch
// threads compute it (0: on the calling thread alone) and as Track computes it when the input
// has none (1: the two images side by side via cv::parallel_for_). Same result either way.
void BM_FrontEnd(benchmark::State& state) {
  const Flight& flight = RenderedFlight();
  const VoFrontEnd front_end(flight.rig, VoOptions{});
  const bool parallel = state.range(0) != 0;
  int k = 0;
  VoFrameFeatures features;
  for (auto _ : state) {
    features = front_end.Compute(flight.frames[k], parallel);
    k = (k + 1) % kFrames;
    benchmark::DoNotOptimize(features.u_right.data());
  }
  features = front_end.Compute(flight.frames[0], parallel);  // the counters: of frame 0
  state.counters["features"] = features.left.size();
  state.counters["stereo_points"] = features.stereo_points;
}
// Process CPU, so that /1 counts the OpenCV thread that extracts the second image.
BENCHMARK(BM_FrontEnd)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond)->MeasureProcessCPUTime();

// What is left on RunVo's tracking thread once the prefetch threads have computed the front
// end: tracking + local mapping of the 60 frames (λ = the first argument; the second: 1 with
// the alignment to landmark templates, the default, 0 without), features precomputed outside
// the timed loop. ms_per_frame is that thread's cost per frame.
void BM_TrackPrefetched(benchmark::State& state) {
  const Flight& flight = RenderedFlight();
  VoOptions options;
  options.normal_weight = static_cast<double>(state.range(0));
  options.align_tracked_features = state.range(1) != 0;
  const VoFrontEnd front_end(flight.rig, options);
  std::vector<VoFrameInput> inputs = flight.frames;
  for (VoFrameInput& input : inputs) {
    input.features = std::make_shared<const VoFrameFeatures>(front_end.Compute(input, false));
  }
  int keyframes = 0;
  for (auto _ : state) {
    StereoOdometry vo(flight.rig, options);
    for (const VoFrameInput& input : inputs) vo.Track(input);
    keyframes = vo.report().num_keyframes;
  }
  state.counters["keyframes"] = keyframes;
  state.counters["ms_per_frame"] =
      benchmark::Counter(kFrames, benchmark::Counter::kIsIterationInvariantRate |
                                      benchmark::Counter::kInvert);
}
BENCHMARK(BM_TrackPrefetched)
    ->Args({0, 0})
    ->Args({0, 1})
    ->Args({2000, 1})
    ->Unit(benchmark::kMillisecond)
    ->Iterations(3);

// Decoding one left frame of the rendered flight, written as the renderer writes it (8-bit
// gray PNG, OpenCV's default compression): 0 = cv::imread, 1 = ReadFlightImage (what the
// flight reader uses).
void BM_ReadFrame(benchmark::State& state) {
  const std::string path = "/tmp/pavemap_vo_bench_frame.png";
  cv::imwrite(path, RenderedFlight().frames[0].left_gray);
  for (auto _ : state) {
    benchmark::DoNotOptimize(state.range(0) == 0 ? cv::imread(path, cv::IMREAD_UNCHANGED)
                                                 : ReadFlightImage(path));
  }
  std::remove(path.c_str());
}
BENCHMARK(BM_ReadFrame)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace pavemap

BENCHMARK_MAIN();
