#include "ba/run_ba.h"

#include <glog/logging.h>

#include <algorithm>
#include <atomic>
#include <exception>
#include <filesystem>
#include <functional>
#include <mutex>
#include <nlohmann/json.hpp>
#include <stdexcept>
#include <thread>
#include <vector>

#include "ba/normal_consistency.h"
#include "ba/sparse_map_io.h"
#include "core/error.h"
#include "core/timer.h"
#include "io/atomic_write.h"
#include "io/json_file.h"
#include "io/trajectory_io.h"

namespace pavemap {
namespace {

// The input file's observations, a chunk at a time, for the streamed BA.
class FileObservationSource : public ObservationSource {
 public:
  explicit FileObservationSource(const std::string& path) : reader_(path) {}
  bool Next(std::vector<StereoObservation>* observations) override {
    return reader_.Read(kChunkObservations, observations);
  }
  static constexpr size_t kChunkObservations = 1 << 16;  // 3 MiB in memory

 private:
  SparseMapObservationReader reader_;
};

// Solves over the keyframes with only their observations in memory (the others streamed
// from the input file for the non-keyframe re-estimation); `rejected` flags the input's
// observations the BA rejected, for WriteStreamed.
BaSummary SolveStreamed(const BundleAdjuster& adjuster, const std::string& input, SparseMap* map,
                        std::vector<char>* rejected,
                        const std::function<void()>& before_other_frames) {
  FileObservationSource source(input);
  return adjuster.Solve(BaProblemConfig::AllKeyframes(*map), map, &source, rejected,
                        before_other_frames);
}

// Writes the optimised map by streaming the input's observations again, without the
// rejected ones. Bytes are those of the in-memory Solve + WriteSparseMap (tested).
void WriteStreamed(const std::string& input, const std::string& output, const SparseMap& map,
                   const std::vector<char>& rejected) {
  const uint64_t kept = static_cast<uint64_t>(std::count(rejected.begin(), rejected.end(), 0));
  SparseMapWriter writer(output, map, kept);
  SparseMapObservationReader reader(input);
  std::vector<StereoObservation> chunk;
  uint64_t index = 0;
  while (reader.Read(FileObservationSource::kChunkObservations, &chunk)) {
    for (const StereoObservation& observation : chunk) {
      if (!rejected.at(index++)) writer.Add(observation);
    }
  }
  writer.Commit();
}

// The grounds the VO left unmeasured (it measures only the keyframes' when it runs without
// the normal factor), measured for a BA with the factor: its re-estimation of the other
// frames reads them, its keyframe solves do not. So they are measured on background threads
// (one fewer than ba.num_threads, at least one) while the keyframes are solved, and Finish,
// called before the re-estimation, measures what is left on the calling thread too and
// waits. Each ground is a function of its frame's images: the map does not depend on the
// order or on the thread count.
class GroundMeasurement {
 public:
  GroundMeasurement(const BaRunOptions& options, SparseMap* map) : options_(options) {
    for (MapFrame& frame : map->frames) {
      if (!frame.ground.measured) unmeasured_.push_back(&frame);
    }
    if (unmeasured_.empty()) return;
    if (!options.measure_ground) {
      LOG(WARNING) << "ba: " << unmeasured_.size() << " frames have no ground normal (the VO "
                   << "measured the keyframes' only) and nothing to measure them with here: "
                   << "they are re-estimated without the normal factor";
      return;
    }
    const int hardware = std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
    const int threads = options.ba.num_threads > 0 ? options.ba.num_threads : hardware;
    const int background = std::min<int>(std::max(1, threads - 1), unmeasured_.size());
    for (int t = 0; t < background; ++t) threads_.emplace_back([this] { Work(); });
  }

  ~GroundMeasurement() {
    next_ = unmeasured_.size();  // an exception left Finish uncalled: stop soon
    for (std::thread& thread : threads_) thread.join();
  }

  GroundMeasurement(const GroundMeasurement&) = delete;
  GroundMeasurement& operator=(const GroundMeasurement&) = delete;

  // Rethrows the measurer's first exception.
  void Finish() {
    if (finished_) return;
    finished_ = true;
    if (!threads_.empty()) Work();
    for (std::thread& thread : threads_) thread.join();
    threads_.clear();
    if (error_) std::rethrow_exception(error_);
    seconds_ = timer_.ElapsedSeconds();
    if (options_.verbose && options_.measure_ground && !unmeasured_.empty()) {
      LOG(INFO) << "ba: measured the ground normals of " << unmeasured_.size()
                << " frames for the normal factor (" << seconds_ << " s, beside the solve)";
    }
  }

  // Fills the summary's ground fields (after Finish).
  void AddTo(BaSummary* summary) const {
    const int count = static_cast<int>(unmeasured_.size());
    summary->num_grounds_measured = options_.measure_ground ? count : 0;
    summary->num_grounds_missing = options_.measure_ground ? 0 : count;
    summary->grounds_time_s = seconds_;
  }

 private:
  void Work() {
    for (size_t k = next_++; k < unmeasured_.size(); k = next_++) {
      try {
        FrameGroundNormal ground = options_.measure_ground(unmeasured_[k]->frame_index);
        if (ground.valid) ground.normal_in_cam.normalize();  // as the VO stores them
        ground.measured = true;
        unmeasured_[k]->ground = ground;  // this frame's alone: no lock
      } catch (...) {
        const std::lock_guard<std::mutex> lock(error_mutex_);
        if (!error_) error_ = std::current_exception();
        next_ = unmeasured_.size();
      }
    }
  }

  const BaRunOptions& options_;
  std::vector<MapFrame*> unmeasured_;
  const Timer timer_;
  std::atomic<size_t> next_{0};
  std::vector<std::thread> threads_;
  std::mutex error_mutex_;
  std::exception_ptr error_;
  bool finished_ = false;
  double seconds_ = 0.0;
};

// One full BA of `map` with `options`, streamed or in memory (see RunBa).
BaSummary SolveMap(const BaOptions& options, const std::string& input, bool streamed,
                   SparseMap* map, std::vector<char>* rejected,
                   const std::function<void()>& before_other_frames = nullptr) {
  const BundleAdjuster adjuster(options);
  if (streamed) return SolveStreamed(adjuster, input, map, rejected, before_other_frames);
  return adjuster.Solve(BaProblemConfig::AllKeyframes(*map), map, before_other_frames);
}

// SolveMap with the factor: the unmeasured grounds are measured beside the keyframe solves.
BaSummary SolveMapWithNormals(const BaRunOptions& run, const std::string& input, bool streamed,
                              SparseMap* map, std::vector<char>* rejected) {
  GroundMeasurement grounds(run, map);
  BaSummary summary =
      SolveMap(run.ba, input, streamed, map, rejected, [&] { grounds.Finish(); });
  grounds.Finish();  // a map without other frames never calls it
  grounds.AddTo(&summary);
  return summary;
}

// BaOptions::normal_test: the image-only BA of `map`, the test on its result, and then
// either that BA's result (the normals disagree with the images) or the BA with the normal
// factor of the input map. Fills the summary's test fields.
BaSummary SolveWithNormalTest(const BaRunOptions& run, const std::string& input,
                              bool streamed, SparseMap* map, std::vector<char>* rejected) {
  const BaOptions& options = run.ba;
  BaOptions image_only = options;
  image_only.normal_weight = 0.0;
  SparseMap tested = *map;
  std::vector<char> tested_rejected;
  LOG(INFO) << "ba: the image-only BA, for the normal test";
  BaSummary image_only_summary = SolveMap(image_only, input, streamed, &tested, &tested_rejected);
  const double image_only_time_s = image_only_summary.total_time_s;
  LOG(INFO) << "ba: normal test on the image-only BA's keyframes";
  NormalConsistencyOptions test_options;
  test_options.segment_keyframes = options.segment_keyframes;
  test_options.function_tolerance = options.function_tolerance;
  test_options.pyramid_scale_factor = options.pyramid_scale_factor;
  test_options.stereo_disparity_weight = options.stereo_disparity_weight;
  test_options.decide_above_chi2_per_dof = options.normal_test_max_chi2_per_dof;
  const NormalConsistency test = TestNormalConsistency(tested, test_options);
  // A map too small to test gets the factor, as the method has it.
  const bool use_normals =
      !test.valid || test.chi2_per_dof <= options.normal_test_max_chi2_per_dof;
  BaSummary summary;
  if (use_normals) {
    LOG(INFO) << "ba: the normals agree with the images: the BA with the normal factor";
    tested = SparseMap();  // not needed any more: free it before the second BA
    tested_rejected = {};
    summary = SolveMapWithNormals(run, input, streamed, map, rejected);
  } else {
    *map = std::move(tested);
    *rejected = std::move(tested_rejected);
    summary = std::move(image_only_summary);
  }
  summary.normal_test_ran = true;
  summary.normal_test = test;
  summary.normal_factor_used = use_normals;
  summary.normal_test_time_s = image_only_time_s + test.time_s;
  // The image-only BA is the result when the factor is left out, an extra cost otherwise.
  summary.total_time_s += use_normals ? summary.normal_test_time_s : test.time_s;
  return summary;
}

void LogNormalTest(const BaSummary& summary) {
  const NormalConsistency& test = summary.normal_test;
  if (!test.valid) {
    LOG(INFO) << "ba: normal test: too few keyframes with ground normals to test; the normal "
                 "factor is used as configured";
    return;
  }
  LOG(INFO) << "ba: normal test: chi2 " << (test.decided_early ? "at least " : "") << test.chi2
            << " over " << test.dof << " dof = " << test.chi2_per_dof << " per dof (sigma_px "
            << test.sigma_px << ", sigma_n " << test.sigma_normal_deg << " deg, "
            << test.num_segments << " of " << test.segments_in_map << " segment(s)"
            << (test.decided_early ? ", stopped once above the threshold" : "") << ", "
            << test.time_s << " s): "
            << (summary.normal_factor_used
                    ? "the frame normals agree with the images, the normal factor is used"
                    : "the frame normals disagree with the images (the road is not one plane "
                      "at the VO's precision), the normal factor is left out");
}

}  // namespace

void BaRunOptions::Check() const {
  if (directory.empty()) throw std::invalid_argument("field 'directory': expected a directory");
  ba.Check();
}

std::vector<StampedPose> MapTrajectory(const SparseMap& map, bool keyframes_only) {
  std::vector<StampedPose> poses;
  for (const MapFrame& frame : map.frames) {
    if (keyframes_only && !frame.is_keyframe) continue;
    poses.push_back({frame.timestamp_s, frame.cam_from_world.Inverse()});
  }
  return poses;
}

BaSummary RunBa(const BaRunOptions& options) {
  options.Check();
  const std::filesystem::path directory(options.directory);
  const std::string input =
      options.input_map.empty() ? (directory / kSparseMapFileName).string() : options.input_map;
  if (!std::filesystem::exists(input)) {
    ThrowInputError(input, "no sparse map here (run `pavemap vo` first, or pass --map)");
  }
  // Only the keyframes' observations stay in memory (a few percent of a flight's); the other
  // frames' are streamed from the file. A file whose observations are not in frame order
  // (never written by pavemap's VO) is read whole instead.
  SparseMapFileInfo info;
  SparseMap map = ReadSparseMap(input, SparseMapParts::kKeyframeObservations, &info);
  if (!info.observations_in_frame_order) map = ReadSparseMap(input);
  CreateDirectories(directory.string());
  WriteTumTrajectory((directory / "keyframes_vo.tum").string(), MapTrajectory(map, true));
  WriteTumTrajectory((directory / "trajectory_vo.tum").string(), MapTrajectory(map, false));

  if (options.verbose) {
    LOG(INFO) << "ba: " << map.frames.size() << " frames, " << map.landmarks.size()
              << " landmarks, " << info.num_observations << " observations from " << input
              << "; options " << BaOptionsToJson(options.ba).dump();
  }
  const std::string output = (directory / kOptimisedSparseMapFileName).string();
  const bool streamed = info.observations_in_frame_order;
  std::vector<char> rejected;
  BaSummary summary;
  if (options.ba.normal_weight > 0.0 && options.ba.normal_test) {
    summary = SolveWithNormalTest(options, input, streamed, &map, &rejected);
    if (options.verbose) LogNormalTest(summary);
  } else {
    summary = options.ba.normal_weight > 0.0
                  ? SolveMapWithNormals(options, input, streamed, &map, &rejected)
                  : SolveMap(options.ba, input, streamed, &map, &rejected);
  }
  if (streamed) {
    WriteStreamed(input, output, map, rejected);
  } else {
    WriteSparseMap(output, map);
  }
  WriteTumTrajectory((directory / "keyframes.tum").string(), MapTrajectory(map, true));
  WriteTumTrajectory((directory / "trajectory.tum").string(), MapTrajectory(map, false));
  nlohmann::ordered_json report;
  report["input_map"] = input;
  report["options"] = BaOptionsToJson(options.ba);
  report["summary"] = BaSummaryToJson(summary);
  WriteJsonFile((directory / "ba_report.json").string(), report);
  if (options.verbose) {
    LOG(INFO) << "ba: " << summary.num_keyframes << " keyframes, cost "
              << summary.initial_cost << " -> " << summary.final_cost << " in "
              << summary.num_iterations << " iterations, pixel sigma "
              << summary.pixel_sigma_used << " px, " << summary.num_outliers_removed
              << " outliers removed, n_w moved " << summary.normal_in_world_change_deg
              << " deg, " << summary.num_frames_refined << " frames re-estimated, "
              << summary.total_time_s << " s";
  }
  if (!summary.IsSolutionUsable()) {
    LOG(WARNING) << "ba: Ceres reported an unusable solution ("
                 << summary.first_solve.termination << ", " << summary.second_solve.termination
                 << ")";
  }
  return summary;
}

}  // namespace pavemap
