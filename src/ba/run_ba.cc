#include "ba/run_ba.h"

#include <glog/logging.h>

#include <algorithm>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <stdexcept>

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

// Solves over the keyframes with only their observations in memory, and writes the
// optimised map by streaming the input's observations again, without the rejected ones.
// Results and bytes are those of the in-memory Solve + WriteSparseMap (tested).
BaSummary SolveStreamed(const BundleAdjuster& adjuster, const std::string& input,
                        const std::string& output, SparseMap* map) {
  std::vector<char> rejected;
  BaSummary summary;
  {
    FileObservationSource source(input);
    summary = adjuster.Solve(BaProblemConfig::AllKeyframes(*map), map, &source, &rejected);
  }
  const uint64_t kept = static_cast<uint64_t>(std::count(rejected.begin(), rejected.end(), 0));
  SparseMapWriter writer(output, *map, kept);
  SparseMapObservationReader reader(input);
  std::vector<StereoObservation> chunk;
  uint64_t index = 0;
  while (reader.Read(FileObservationSource::kChunkObservations, &chunk)) {
    for (const StereoObservation& observation : chunk) {
      if (!rejected.at(index++)) writer.Add(observation);
    }
  }
  writer.Commit();
  return summary;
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
  const BundleAdjuster adjuster(options.ba);
  const std::string output = (directory / kOptimisedSparseMapFileName).string();
  BaSummary summary;
  if (info.observations_in_frame_order) {
    summary = SolveStreamed(adjuster, input, output, &map);
  } else {
    summary = adjuster.Solve(BaProblemConfig::AllKeyframes(map), &map);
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
              << summary.num_iterations << " iterations, " << summary.num_outliers_removed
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
