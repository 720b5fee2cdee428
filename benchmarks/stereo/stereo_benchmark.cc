// Per-frame cost of the stereo stage on an 824x449 pair (a rendered textured plane at 3 m,
// the flight rig of DESIGN.md). results/stereo.md records a run with the machine's load.

#include <benchmark/benchmark.h>

#include <malloc.h>

#include <ctime>
#include <opencv2/imgproc.hpp>

#include "stereo/plane_pair_renderer.h"
#include "stereo/stereo_matcher.h"

namespace pavemap {
namespace {

const testing::PlanePair& Pair() {
  static const testing::PlanePair pair =
      testing::RenderPlanePair(StereoRig(), testing::TiltedNormal(8.0, -5.0), 3.0, 21);
  return pair;
}

StereoOptions OptionsFor(int mode, int subpixel_iterations) {
  StereoOptions options;
  options.mode = static_cast<SgbmMode>(mode);
  options.subpixel_iterations = subpixel_iterations;
  return options;
}

// CPU time of the whole process (all OpenCV worker threads) per iteration: less sensitive to
// other jobs on a shared machine than wall time, which Google Benchmark reports as Time.
class ProcessCpu {
 public:
  ProcessCpu() : start_(std::clock()) {}
  void Report(benchmark::State& state) const {
    state.counters["process_cpu_ms"] = benchmark::Counter(
        1e3 * static_cast<double>(std::clock() - start_) / CLOCKS_PER_SEC / state.iterations());
  }

 private:
  std::clock_t start_;
};

void SetModeLabel(benchmark::State& state) {
  state.SetLabel(ToString(static_cast<SgbmMode>(state.range(0))));
}

// SGBM alone (no sub-pixel refinement), per mode.
void BM_Sgbm(benchmark::State& state) {
  const StereoMatcher matcher(StereoRig(), OptionsFor(static_cast<int>(state.range(0)), 0));
  Pair();  // rendered once, outside the timing
  const ProcessCpu cpu;
  for (auto _ : state) benchmark::DoNotOptimize(matcher.ComputeDisparity(Pair().left, Pair().right));
  cpu.Report(state);
  SetModeLabel(state);
}

// The default disparity: SGBM + sub-pixel refinement.
void BM_Disparity(benchmark::State& state) {
  const StereoMatcher matcher(StereoRig(), OptionsFor(static_cast<int>(state.range(0)), 2));
  Pair();  // rendered once, outside the timing
  const ProcessCpu cpu;
  for (auto _ : state) benchmark::DoNotOptimize(matcher.ComputeDisparity(Pair().left, Pair().right));
  cpu.Report(state);
  SetModeLabel(state);
}

// Keyframe work: disparity + confidence + normal map + full-resolution plane fit.
void BM_FullFrame(benchmark::State& state) {
  const StereoMatcher matcher(StereoRig(), OptionsFor(static_cast<int>(state.range(0)), 2));
  StereoOutputs outputs;
  outputs.normals = true;
  Pair();  // rendered once, outside the timing
  const ProcessCpu cpu;
  for (auto _ : state) benchmark::DoNotOptimize(matcher.Compute(Pair().left, Pair().right, outputs));
  cpu.Report(state);
  SetModeLabel(state);
}

// Every-frame work: the ground-plane fast path (half resolution + photometric refinement).
void BM_GroundPlaneFast(benchmark::State& state) {
  const StereoMatcher matcher(StereoRig(), OptionsFor(static_cast<int>(state.range(0)), 2));
  Pair();  // rendered once, outside the timing
  const ProcessCpu cpu;
  for (auto _ : state) benchmark::DoNotOptimize(matcher.ComputeGroundPlane(Pair().left, Pair().right));
  cpu.Report(state);
  SetModeLabel(state);
}

// The steps of the fast path apart (default options): 0 = half-resolution pair (INTER_AREA)
// + SGBM + sub-pixel refinement, 1 = RANSAC + least-squares plane fit on the samples,
// 2 = photometric refinement at full resolution.
void BM_GroundPlaneStep(benchmark::State& state) {
  StereoOptions options;
  if (options.plane_subpixel_iterations >= 0) {  // as ComputeGroundPlane
    options.subpixel_iterations = options.plane_subpixel_iterations;
  }
  const StereoRig rig;
  const StereoMatcher matcher(rig, options);
  const int factor = options.plane_downsample;
  const auto half = [&](const cv::Mat& image) {
    cv::Mat small;
    cv::resize(image, small, cv::Size(image.cols / factor, image.rows / factor), 0, 0,
               cv::INTER_AREA);
    return small;
  };
  const cv::Mat left_small = half(Pair().left(cv::Rect(0, 0, rig.width / factor * factor,
                                                       rig.height / factor * factor)));
  const cv::Mat right_small = half(Pair().right(cv::Rect(0, 0, rig.width / factor * factor,
                                                         rig.height / factor * factor)));
  const cv::Mat disparity = matcher.ComputeDisparity(left_small, right_small, factor);
  const StereoRig small_rig = DownsampleRig(rig, factor);
  const std::vector<DisparitySample> samples =
      SampleDisparity(disparity, options.plane_sample_stride);
  const GroundPlane fitted = FitGroundPlane(samples, small_rig, options, ValidRatio(disparity));
  StereoOptions full_options = options;
  full_options.ransac_threshold *= factor;
  const ProcessCpu cpu;
  for (auto _ : state) {
    if (state.range(0) == 0) {
      benchmark::DoNotOptimize(
          matcher.ComputeDisparity(half(Pair().left), half(Pair().right), factor));
    } else if (state.range(0) == 1) {
      benchmark::DoNotOptimize(FitGroundPlane(samples, small_rig, options, 1.0));
    } else {
      GroundPlane plane = fitted;
      benchmark::DoNotOptimize(RefinePlanePhotometric(Pair().left, Pair().right, disparity,
                                                      factor, rig, full_options, &plane));
    }
  }
  cpu.Report(state);
  state.counters["samples"] = static_cast<double>(samples.size());
}

// The per-frame ground plane by seed (default options otherwise): 0 = sparse row-search
// stereo + RANSAC + photometric refinement, 1 = half-resolution SGBM seed.
void BM_GroundPlaneSeed(benchmark::State& state) {
  StereoOptions options;
  options.plane_seed = state.range(0) == 0 ? PlaneSeed::kSparse : PlaneSeed::kSgbm;
  const StereoMatcher matcher(StereoRig(), options);
  Pair();  // rendered once, outside the timing
  const ProcessCpu cpu;
  for (auto _ : state) benchmark::DoNotOptimize(matcher.ComputeGroundPlane(Pair().left, Pair().right));
  cpu.Report(state);
}

// The steps of the sparse seed apart, for a grid stride of range(1) pixels: 0 = row-search
// matches, 1 = RANSAC + least-squares fit on them, 2 = photometric refinement at full
// resolution over the inlier cells.
void BM_GroundPlaneSparseStep(benchmark::State& state) {
  StereoOptions options;
  options.plane_seed_stride = static_cast<int>(state.range(1));
  const StereoRig rig;
  const StereoMatcher matcher(rig, options);
  StereoOptions full_options = options;
  full_options.ransac_threshold *= options.plane_downsample;
  full_options.max_rms_px *= options.plane_downsample;
  const auto match = [&] {
    return SparseRowMatches(Pair().left, Pair().right, matcher.min_disparity(),
                            matcher.num_disparities(), options.plane_seed_stride,
                            options.plane_seed_radius, options.plane_seed_min_score);
  };
  const std::vector<DisparitySample> samples = match();
  const GroundPlane fitted = FitGroundPlane(samples, rig, full_options, 1.0);
  const ProcessCpu cpu;
  for (auto _ : state) {
    if (state.range(0) == 0) {
      benchmark::DoNotOptimize(match());
    } else if (state.range(0) == 1) {
      benchmark::DoNotOptimize(FitGroundPlane(samples, rig, full_options, 1.0));
    } else {
      GroundPlane plane = fitted;
      benchmark::DoNotOptimize(RefinePlanePhotometricSparse(
          Pair().left, Pair().right, samples, options.plane_seed_stride, rig, full_options, &plane));
    }
  }
  cpu.Report(state);
  state.counters["samples"] = static_cast<double>(samples.size());
}

void BM_NormalMap(benchmark::State& state) {
  const StereoMatcher matcher{StereoRig(), StereoOptions()};
  const cv::Mat disparity = matcher.ComputeDisparity(Pair().left, Pair().right);
  Pair();  // rendered once, outside the timing
  const ProcessCpu cpu;
  for (auto _ : state) {
    benchmark::DoNotOptimize(NormalMapFromDisparity(disparity, StereoRig(), 15, 0.5));
  }
  cpu.Report(state);
}

void Modes(benchmark::internal::Benchmark* b) {
  for (SgbmMode mode : {SgbmMode::kSgbm3Way, SgbmMode::kSgbm, SgbmMode::kHh4, SgbmMode::kHh}) {
    b->Arg(static_cast<int>(mode));
  }
  b->Unit(benchmark::kMillisecond)->UseRealTime();
}

BENCHMARK(BM_Sgbm)->Apply(Modes);
BENCHMARK(BM_Disparity)->Apply(Modes);
BENCHMARK(BM_FullFrame)->Apply(Modes);
BENCHMARK(BM_GroundPlaneFast)->Apply(Modes);
BENCHMARK(BM_GroundPlaneStep)->DenseRange(0, 2)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_GroundPlaneSeed)->DenseRange(0, 1)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_GroundPlaneSparseStep)
    ->ArgsProduct({{0, 1, 2}, {8, 12, 16}})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();
BENCHMARK(BM_NormalMap)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace
}  // namespace pavemap

// The allocator settings of the pavemap binary (pipelines/main.cc): freed image buffers are
// kept for reuse instead of being page-faulted in again each call, as in the pipeline.
int main(int argc, char** argv) {
  mallopt(M_MMAP_THRESHOLD, 32 << 20);
  mallopt(M_TRIM_THRESHOLD, 256 << 20);
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
