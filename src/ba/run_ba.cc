#include "ba/run_ba.h"

#include <glog/logging.h>

#include <algorithm>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <stdexcept>

#include "ba/normal_consistency.h"
#include "ba/sparse_map_io.h"
#include "core/error.h"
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
                        std::vector<char>* rejected) {
  FileObservationSource source(input);
  return adjuster.Solve(BaProblemConfig::AllKeyframes(*map), map, &source, rejected);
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

// One full BA of `map` with `options`, streamed or in memory (see RunBa).
BaSummary SolveMap(const BaOptions& options, const std::string& input, bool streamed,
                   SparseMap* map, std::vector<char>* rejected) {
  const BundleAdjuster adjuster(options);
  if (streamed) return SolveStreamed(adjuster, input, map, rejected);
  return adjuster.Solve(BaProblemConfig::AllKeyframes(*map), map);
}

// BaOptions::normal_test: the image-only BA of `map`, the test on its result, and then
// either that BA's result (the normals disagree with the images) or the BA with the normal
// factor of the input map. Fills the summary's test fields.
BaSummary SolveWithNormalTest(const BaOptions& options, const std::string& input,
                              bool streamed, SparseMap* map, std::vector<char>* rejected) {
  BaOptions image_only = options;
  image_only.normal_weight = 0.0;
  SparseMap tested = *map;
  std::vector<char> tested_rejected;
  BaSummary image_only_summary = SolveMap(image_only, input, streamed, &tested, &tested_rejected);
  const double image_only_time_s = image_only_summary.total_time_s;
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
    tested = SparseMap();  // not needed any more: free it before the second BA
    tested_rejected = {};
    summary = SolveMap(options, input, streamed, map, rejected);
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
    summary = SolveWithNormalTest(options.ba, input, streamed, &map, &rejected);
    if (options.verbose) LogNormalTest(summary);
  } else {
    summary = SolveMap(options.ba, input, streamed, &map, &rejected);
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
