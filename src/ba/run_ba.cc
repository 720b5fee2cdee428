#include "ba/run_ba.h"

#include <glog/logging.h>

#include <filesystem>
#include <nlohmann/json.hpp>
#include <stdexcept>

#include "ba/sparse_map_io.h"
#include "core/error.h"
#include "io/atomic_write.h"
#include "io/json_file.h"
#include "io/trajectory_io.h"

namespace pavemap {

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
  SparseMap map = ReadSparseMap(input);
  CreateDirectories(directory.string());
  WriteTumTrajectory((directory / "keyframes_vo.tum").string(), MapTrajectory(map, true));
  WriteTumTrajectory((directory / "trajectory_vo.tum").string(), MapTrajectory(map, false));

  if (options.verbose) {
    LOG(INFO) << "ba: " << map.frames.size() << " frames, " << map.landmarks.size()
              << " landmarks, " << map.observations.size() << " observations from " << input
              << "; options " << BaOptionsToJson(options.ba).dump();
  }
  const BundleAdjuster adjuster(options.ba);
  const BaSummary summary = adjuster.Solve(BaProblemConfig::AllKeyframes(map), &map);

  WriteSparseMap((directory / kOptimisedSparseMapFileName).string(), map);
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
