#pragma once

// The `pavemap vo FLIGHT -o OUT` stage: streams a flight's frames through the stereo VO and
// writes into OUT (every file atomically):
//   map.bin          the sparse map (keyframes, landmarks, observations, frame normals, n_w),
//                    format in ba/sparse_map_io.h; read by `pavemap ba` and fusion
//   trajectory.tum   every tracked frame, world_from_cam in the odometry world frame
//   keyframes.tum    the keyframes (VO poses, before the full BA)
//   vo_report.json   {"flight", "options", "summary", "report"}: totals, input warnings and
//                    frames dropped from the frame list (timestamp jumps); per-frame timings
//                    and counts, the tracking gaps (frames, reason, how tracking resumed)
// The VO never includes the stereo module: the caller's FramePreprocessor fills each frame's
// dense disparity, and its VoGroundMeasurer the ground normals (pipelines/ use src/stereo),
// or they stay empty.

#include <nlohmann/json_fwd.hpp>

#include <functional>
#include <string>

#include "io/flight_reader.h"
#include "vo/stereo_odometry.h"
#include "vo/vo_options.h"

namespace pavemap {

inline constexpr char kVoReportFileName[] = "vo_report.json";

struct VoRunOptions {
  // The flight directory and the output directory (created when missing).
  std::string flight_dir;
  std::string output_dir;
  FlightReaderOptions input;
  VoOptions vo;
  // Process only the first this many frames (0 = all), e.g. for quick looks.
  int max_frames = 0;
  // Log progress through glog.
  bool verbose = true;
  // Threads that load frames and run the preprocessor AHEAD of the tracking thread (the frames
  // k+1, k+2, ... are decoded and get their ground normal while frame k is tracked). 0 = one
  // per OpenCV thread (cv::getNumThreads()) when that is above 1, else none; 1+ = that many;
  // -1 = none (load, preprocess and track one frame after the other). The VO consumes the
  // frames strictly in order and the preprocessor is a function of the frame alone, so the
  // outputs are byte-identical whatever this is.
  int prefetch_threads = 0;
  // Where the VO keeps the keyframes and landmarks that tracking has left (the outputs do
  // not depend on it; docs/vo.md "Memory").
  VoSpillOptions spill;

  // Throws std::invalid_argument naming the field.
  void Check() const;
};

// Fills input->disparity and input->ground from the loaded frame (input->left_gray and
// right_gray are already set; frame.left_color is empty: the VO reads no colour). May leave
// them empty/invalid. With prefetch threads it is
// called from those threads, for several frames at once: it must be thread-safe and must not
// depend on the order of the calls (input->frame_index says which frame it is).
using VoFramePreprocessor = std::function<void(const StereoFrame& frame, VoFrameInput* input)>;

// Measures a frame's ground normal n_k from its rectified gray pair (pipelines/ use the stereo
// module's plane fit). Thread-safe, a function of the images alone; may return an invalid
// ground, must return a measured one.
using VoGroundMeasurer =
    std::function<FrameGroundNormal(const cv::Mat& left_gray, const cv::Mat& right_gray)>;

struct VoRunSummary {
  int num_frames = 0;    // frames in the flight (or max_frames)
  int num_loaded = 0;    // frames that could be read
  int num_tracked = 0;
  int num_keyframes = 0;
  int num_gaps = 0;
  double seconds = 0.0;
};

// Throws InputError for a bad flight directory. Unreadable frames under the skip policy are
// warnings and count as untracked (they open or extend a gap in the report).
//
// `measure_ground` (optional) gives the frames their ground normal. With vo.normal_weight > 0
// the pose optimisation of every frame needs it: every loaded frame is measured before it is
// tracked (on the prefetch threads). With vo.normal_weight = 0 tracking reads none, so only
// the keyframes are measured, after they are made (on a thread of its own beside the
// tracking), and the other frames' grounds stay unmeasured in map.bin (`pavemap ba` measures
// them if its normal factor needs them); map.bin is otherwise what measuring every frame
// gives, and the trajectories are the same.
VoRunSummary RunVo(const VoRunOptions& options, const VoFramePreprocessor& preprocess,
                   const VoGroundMeasurer& measure_ground = nullptr);

}  // namespace pavemap
