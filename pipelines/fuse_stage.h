#pragma once

// The map stage: dense stereo at the keyframes, fused with their optimised poses into the
// georeferenced pavement map. Lives in pipelines because it reads the BA's sparse-map file
// (the mapping library itself never includes ba or eval headers).
//
// Reads  OUT/ba/map_ba.bin (else OUT/vo/map.bin, else --map), or a TUM pose file instead
//        OUT/enu_from_world.json (when present: the map is in local ENU)
// Writes OUT/map.ply, OUT/damage.csv, OUT/damage.geojson (georeferenced only),
//        OUT/fuse_report.json

#include <nlohmann/json_fwd.hpp>
#include <string>

#include "pipelines/pipeline_config.h"

namespace pavemap {

class RigStereoPrefetch;

// What frame the poses of a TUM pose file are in.
enum class PosesFrame {
  kWorld,  // the odometry world frame (enu_from_world.json maps it to ENU when present)
  kEnu,    // local ENU already (groundtruth/poses.tum); origin from groundtruth/origin.json
};
const char* ToString(PosesFrame frame);
PosesFrame ParsePosesFrame(const std::string& name, const std::string& context);

struct FuseOptions {
  // The reconstruction's output directory: inputs are looked up and outputs written here.
  std::string output_dir;
  // The flight; empty: "flight_dir" of OUT/report.json.
  std::string flight_dir;
  // Sparse map with the keyframes and their optimised poses; empty: OUT/ba/map_ba.bin, else
  // OUT/vo/map.bin. Ignored when poses_path is set.
  std::string sparse_map_path;
  // Alternative to the sparse map: world_from_cam poses (TUM) of the flight's frames, with
  // keyframes chosen every keyframe_spacing_m of travel (e.g. the ground truth, to measure
  // fusion alone).
  std::string poses_path;
  PosesFrame poses_frame = PosesFrame::kWorld;
  double keyframe_spacing_m = 0.3;
  // enu_from_world (as the eval stage writes it); empty: OUT/enu_from_world.json if present.
  std::string enu_from_world_path;
  // Fuse at most this many keyframes (< 0: all); for quick runs.
  int max_keyframes = -1;
  // Stereo, mapping and input options.
  PipelineConfig config;
  // Rig stereo already computed for some keyframes (by frame index; reconstruct computes it
  // during the BA), computed here for the others; same results either way. Not owned.
  const RigStereoPrefetch* prefetched_rig_stereo = nullptr;

  void Check() const;
};

struct FuseSummary {
  int num_keyframes = 0;
  long num_points = 0;
  int num_damage_candidates = 0;
  bool georeferenced = false;
  double stereo_ms_per_keyframe = 0.0;  // rig + motion stereo (prefetched: its own time)
  int rig_prefetched_keyframes = 0;      // keyframes whose rig stereo was prefetched
  double fusion_ms_per_keyframe = 0.0;  // integration + tile finishing (filters, surface fit)
  double wall_s = 0.0;
  double peak_rss_mib = 0.0;
};
nlohmann::ordered_json FuseSummaryToJson(const FuseSummary& summary);

// Throws InputError for missing or malformed inputs (naming the file). With more than one
// OpenCV thread the keyframes' dense stereo runs ahead of the fusion on stereo worker threads
// (one per OpenCV thread, at most 4, each on its own keyframe); the outputs are the same
// whatever the thread count.
FuseSummary RunFuse(const FuseOptions& options);

}  // namespace pavemap
