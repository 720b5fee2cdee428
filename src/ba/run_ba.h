#pragma once

// The `pavemap ba OUT` stage: reads the VO's sparse map from a stage directory, runs the full
// normal-constrained BA and writes, next to it (every file atomically):
//   map_ba.bin         the optimised sparse map (same format as map.bin, see sparse_map_io.h)
//   keyframes.tum      keyframes after the full BA (world_from_cam, odometry world frame)
//   trajectory.tum     every frame of the map after the re-estimation
//   keyframes_vo.tum, trajectory_vo.tum   the same from the input map (the VO alone), so the
//                      VO-only result survives and the stage can be rerun (it never reads
//                      its own outputs)
//   ba_report.json     {"input_map", "options", "summary"}; `pavemap reconstruct` puts the
//                      summary (BaSummaryToJson) into report.json
// Stages talk through files; tests call RunBa directly.

#include <nlohmann/json_fwd.hpp>

#include <functional>
#include <string>

#include "ba/ba_options.h"
#include "ba/bundle_adjuster.h"

namespace pavemap {

inline constexpr char kOptimisedSparseMapFileName[] = "map_ba.bin";

struct BaRunOptions {
  // The stage directory (the VO's output).
  std::string directory;
  // The input map; empty = <directory>/map.bin.
  std::string input_map;
  BaOptions ba;
  // Log the summary through glog when done.
  bool verbose = true;
  // Measures the ground normal of the flight's frame `frame_index` (its index in the frame
  // list, MapFrame::frame_index), for the frames the VO left unmeasured: the VO without the
  // normal factor measures the keyframes' only. Called, on ba.num_threads threads (must be
  // thread-safe), only when the BA uses the factor, whose re-estimation of the other frames
  // reads them. Empty: such frames are re-estimated without the factor (a warning).
  std::function<FrameGroundNormal(int frame_index)> measure_ground;

  // Throws std::invalid_argument naming the field.
  void Check() const;
};

// Throws InputError when the input map is missing or malformed.
BaSummary RunBa(const BaRunOptions& options);

// world_from_cam poses of the map's frames (all, or the keyframes only), in time order.
std::vector<StampedPose> MapTrajectory(const SparseMap& map, bool keyframes_only);

}  // namespace pavemap
