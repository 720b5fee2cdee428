// Feature extraction and stereo matching on a rendered 824x449 pair of a textured ground
// plane seen from 3 m (the per-frame front-end cost of the VO).

#include <benchmark/benchmark.h>

#include "core/timer.h"
#include "features/orb_extractor.h"
#include "features/stereo_matcher.h"
#include "features/textured_plane_world.h"

namespace pavemap {
namespace {

struct Pair {
  StereoRig rig;
  cv::Mat left;
  cv::Mat right;
  cv::Mat disparity;
};

const Pair& RenderedPair() {
  static const Pair pair = [] {
    Pair p;
    Timer timer;
    testing::TexturedPlaneWorld world(p.rig, 3);
    const Rigid3d pose = testing::NadirCamFromScene(0.2, 0.1, 3.0, 2.0, -3.0, 10.0);
    world.Render(pose, &p.left, &p.right);
    p.disparity = world.TrueDisparity(pose);
    return p;
  }();
  return pair;
}

void BM_ExtractLeft(benchmark::State& state) {
  const Pair& pair = RenderedPair();
  FeatureOptions options;
  options.fast_threshold = static_cast<int>(state.range(0));
  options.rotation_invariant = state.range(1) != 0;
  OrbExtractor extractor(options);
  FeatureSet features;
  for (auto _ : state) {
    extractor.Extract(pair.left, &features);
    benchmark::DoNotOptimize(features.descriptors.data);
  }
  state.counters["features"] = features.size();
}
BENCHMARK(BM_ExtractLeft)->Args({7, 1})->Args({12, 1})->Args({20, 1})->Args({20, 0})->Unit(benchmark::kMillisecond);

void BM_MatchStereo(benchmark::State& state) {
  const Pair& pair = RenderedPair();
  OrbExtractor extractor{FeatureOptions{}};
  FeatureSet left;
  FeatureSet right;
  extractor.Extract(pair.left, &left);
  extractor.Extract(pair.right, &right);
  const bool with_prior = state.range(0) != 0;
  StereoMatchOptions options;
  // Arg 1: the direct sub-pixel alignment instead of the peak fit.
  options.direct_subpixel_alignment = state.range(1) != 0;
  options.direct_alignment_blur_px = 0.7;
  std::vector<float> u_right;
  StereoMatchStats stats;
  for (auto _ : state) {
    stats = MatchStereo(left, right, with_prior ? pair.disparity : cv::Mat(), pair.rig, options,
                        &u_right);
    benchmark::DoNotOptimize(u_right.data());
  }
  state.counters["accepted"] = stats.accepted;
}
BENCHMARK(BM_MatchStereo)->Args({0, 0})->Args({1, 0})->Args({1, 1})->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace pavemap

BENCHMARK_MAIN();
