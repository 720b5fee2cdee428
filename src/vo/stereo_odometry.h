#pragma once

// Stereo visual odometry with the ground-normal factor (paper §III-B, III-C). Frames are fed
// one at a time (streamed); the odometry keeps a sparse map of keyframes and landmarks,
// tracks each frame against the local map (motion model → projection matching, PnP RANSAC
// when the prediction is not trusted → pose-only optimisation with λ · normal factor), makes
// keyframes, and runs a local BA over a covisibility window after each keyframe with n_w
// optimised during the first Δ keyframes. It never aborts a flight: a frame that cannot be
// tracked is left out of the trajectory, the gap is recorded, and the map is re-initialised
// from stereo with the motion model bridging the gap.
//
//   StereoOdometry vo(rig, options);
//   for (...) vo.Track(input);
//   const SparseMap& map = vo.map();   // frames (keyframes flagged), landmarks, observations
//   const VoReport& report = vo.report();

#include <nlohmann/json_fwd.hpp>

#include <Eigen/Core>
#include <array>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <iosfwd>
#include <opencv2/core/mat.hpp>
#include <string>
#include <vector>

#include "ba/sparse_map.h"
#include "core/rigid3d.h"
#include "core/stereo_rig.h"
#include "features/orb_extractor.h"
#include "vo/vo_options.h"

namespace pavemap {

// The front end of one frame: the left image's features, their stereo matches in the right
// image, and what that cost. A function of the frame's images and disparity prior alone (not
// of the tracking state), so RunVo computes it on its prefetch threads, ahead of Track.
struct VoFrameFeatures {
  // Keypoints and descriptors; the pyramid is released once the stereo matching has used it
  // unless tracking aligns features to templates (vo.align_tracked_features). The tracker
  // never needs the right image's features.
  FeatureSet left;
  std::vector<float> u_right;  // per left feature: its right-image u, -1 when unmatched
  int stereo_points = 0;       // features with a right-image u
  // Wall and CPU ms of the extraction and matching (CPU of the threads that ran it).
  double wall_ms = 0.0;
  double cpu_ms = 0.0;
};

// What the VO receives per frame (the pipeline computes the disparity and the ground normal).
struct VoFrameInput {
  int frame_index = 0;  // index in the flight's frame list
  double timestamp_s = 0.0;
  cv::Mat left_gray;   // CV_8UC1, rectified
  cv::Mat right_gray;  // CV_8UC1, rectified
  // Optional dense disparity of the left image (CV_32FC1, <= 0 invalid): a stereo prior.
  cv::Mat disparity;
  // The frame's measured ground normal n_k (invalid: no normal factor for this frame; not
  // measured: none either, and StereoOdometry::SetGround may add it later).
  FrameGroundNormal ground;
  // Optional: this frame's front end, computed ahead by VoFrontEnd from the same images,
  // disparity and options (then Track does not extract). Empty: Track computes it.
  std::shared_ptr<const VoFrameFeatures> features;
};

// Computes VoFrameFeatures: ORB features of both images (`vo.features`) and their stereo
// matches (`vo.stereo`), exactly as Track does when the input has none. Thread-safe: Compute
// is const and each call makes its own cv::ORB, so several threads may share one instance.
class VoFrontEnd {
 public:
  // Throws std::invalid_argument when the options or the rig are invalid.
  VoFrontEnd(const StereoRig& rig, const VoOptions& options);

  // Throws std::invalid_argument for images that are not CV_8UC1 of the rig's size or a
  // disparity prior that is not CV_32FC1 of that size (the same message as Track). With
  // `parallel` the two images are extracted side by side through cv::parallel_for_ (cpu_ms
  // is then the process CPU of the step); without, on the calling thread only (cpu_ms is
  // that thread's CPU). The result is the same either way.
  VoFrameFeatures Compute(const VoFrameInput& input, bool parallel) const;

 private:
  StereoRig rig_;
  StereoMatchOptions stereo_options_;
  OrbExtractor extractor_;
  bool keep_pyramid_ = false;
};

enum class TrackingLossReason {
  kTooFewFeatures,  // dark, blurred or textureless frame
  kTooFewMatches,   // features, but neither projection nor PnP found the map
  kTooFewInliers,   // matches, but the pose optimisation kept too few
};
const char* ToString(TrackingLossReason reason);

// Frames [first_frame_index, last_frame_index] (flight indices) that could not be tracked.
struct TrackingGap {
  int first_frame_index = -1;
  int last_frame_index = -1;
  double first_timestamp_s = 0.0;
  double last_timestamp_s = 0.0;
  TrackingLossReason reason = TrackingLossReason::kTooFewFeatures;
  // How tracking resumed: re-initialised from stereo (true) or by tracking the old map again.
  bool reinitialized = false;
};

struct VoFrameStats {
  int frame_index = 0;
  double timestamp_s = 0.0;
  bool tracked = false;
  bool keyframe = false;
  bool used_pnp = false;
  bool used_normal = false;
  int features = 0;
  int stereo_points = 0;
  int matches = 0;
  int inliers = 0;
  // Matches moved to their landmark's template (vo.align_tracked_features), before the pose.
  int aligned = 0;
  // Feature extraction + stereo matching, tracking (matching + pose), local mapping; wall
  // clock ms. The *_cpu_ms are the CPU time of the same steps, which a loaded machine
  // inflates much less than the wall clock (both are reported): the thread's own CPU for
  // tracking and mapping (the tracking thread) and for prefetched features (a RunVo prefetch
  // thread); the process CPU for features that Track extracted itself, both images side by
  // side. With prefetching the features' wall time is spent beside the tracking thread.
  double features_ms = 0.0;
  double tracking_ms = 0.0;
  double mapping_ms = 0.0;
  double features_cpu_ms = 0.0;
  double tracking_cpu_ms = 0.0;
  double mapping_cpu_ms = 0.0;
};

// Where the odometry keeps the keyframes and landmarks that tracking and local mapping no
// longer touch (docs/vo.md "Memory"). Results never depend on these settings.
struct VoSpillOptions {
  // A keyframe that tracking and local mapping have not read while this many keyframes were
  // made goes to an unlinked temporary file, with the landmarks that no keyframe left in
  // memory sees; it is read back when the covisibility graph reaches it again (a return to
  // the same road) and by map.bin's export. 0: everything stays in memory. On new road the
  // keyframes in use (local map, window, fixed ones) are touched at every keyframe, so they
  // stay; a replay touches earlier passes' keyframes in passing, and with 50 the resident set
  // grew with the number of passes (×1/×3/×10: 61/165/356 keyframes, results/memory.md).
  int resident_keyframes = 10;
  // Spilled records are written in pieces of about this size.
  size_t buffer_bytes = 1 << 20;

  // Throws std::invalid_argument naming the field.
  void Check() const;
};

// What the spilling did (counts of records moved each way, and what memory held at the end).
struct VoSpillStats {
  int64_t keyframes_spilled = 0;
  int64_t keyframes_reloaded = 0;
  int64_t landmarks_spilled = 0;
  int64_t landmarks_reloaded = 0;
  int resident_keyframes = 0;  // at the end
  int resident_landmarks = 0;  // at the end
  int max_resident_keyframes = 0;
  int max_resident_landmarks = 0;
  uint64_t file_bytes = 0;
  bool memory_only = false;  // the temporary file could not be used
};

struct VoReport {
  std::vector<VoFrameStats> frames;
  std::vector<TrackingGap> gaps;
  int num_keyframes = 0;
  int num_landmarks = 0;
  int num_culled_landmarks = 0;
  int num_local_ba = 0;
  int num_reinitializations = 0;
  int num_rejected_observations = 0;
  Eigen::Vector3d initial_normal_in_world = Eigen::Vector3d::Zero();
  Eigen::Vector3d normal_in_world = Eigen::Vector3d::Zero();
  bool normal_fixed = false;
  // λ in use at the end (vo.normal_weight, or the last kAuto estimate), that estimate's
  // robust σ (deg) and autocorrelation time (keyframes), and how often λ was re-estimated.
  double normal_weight = 0.0;
  double normal_sigma_deg = 0.0;
  double normal_tau = 0.0;
  int num_normal_weight_updates = 0;
  VoSpillStats spill;
};
// Per-frame timings and counts, the gaps, totals, timing statistics (median, p95) and the
// spill counts. Without `with_frames` its last entry, "frames" (one object per frame, a long
// flight's largest part), holds the string kVoReportFramesPlaceholder instead, for
// WriteJsonWithVoFrames.
nlohmann::ordered_json VoReportToJson(const VoReport& report, bool with_frames = true);
// One entry of VoReportToJson's "frames".
nlohmann::ordered_json VoFrameStatsToJson(const VoFrameStats& frame);
inline constexpr char kVoReportFramesPlaceholder[] = "@pavemap:vo-report-frames@";
// Writes document.dump(2) + "\n" with the value kVoReportFramesPlaceholder (once, at the
// report's "frames", nested `depth` objects deep) replaced by the frames of `report`: the
// same bytes as with VoReportToJson(report) in its place, one frame's JSON in memory at a
// time. Throws std::invalid_argument when the placeholder is missing.
void WriteJsonWithVoFrames(std::ostream& out, const nlohmann::ordered_json& document,
                           const VoReport& report, int depth);

class StereoOdometry {
 public:
  // Throws std::invalid_argument when the options or the rig are invalid.
  StereoOdometry(const StereoRig& rig, const VoOptions& options,
                 const VoSpillOptions& spill = VoSpillOptions());
  ~StereoOdometry();
  StereoOdometry(const StereoOdometry&) = delete;
  StereoOdometry& operator=(const StereoOdometry&) = delete;

  // Tracks one frame (frames in time order). Returns true when the frame was tracked (or
  // started a map). Never throws for bad image content; throws std::invalid_argument for a
  // wrong image type or size.
  bool Track(const VoFrameInput& input);
  // The ground normal of a tracked frame that Track got unmeasured (input.ground.measured
  // false), measured afterwards: the map then holds what it would have held had the frame
  // come with it. With vo.normal_weight = 0 nothing in tracking reads a frame's ground, so the
  // caller may measure only the keyframes' (the VO's n_w is the first valid keyframe's), and
  // later. Call it in frame order. Throws std::invalid_argument for a frame that was not
  // tracked or already has its ground, or an unmeasured `ground`.
  void SetGround(int frame_index, const FrameGroundNormal& ground);
  // Optional: the flight has about this many frames. The per-frame lists (poses, report
  // entries, record spans) are then allocated once instead of growing by doubling, which
  // holds both copies while it moves them (a long flight's largest transient).
  void Reserve(int num_frames);

  // The map so far: every tracked frame in time order (keyframes flagged, poses
  // cam_from_world in the odometry world frame = the first tracked camera), the valid
  // landmarks, the observations (keyframes always; every tracked frame when
  // record_frame_observations), the frames' ground normals and n_w.
  const SparseMap& map() const;
  // Writes map() to a sparse-map file (ba/sparse_map_io.h; the same bytes as
  // WriteSparseMap(path, map())) straight from the tracker's records and the spill file,
  // without building the map's observations in memory (they are most of a long flight's
  // memory otherwise).
  struct MapCounts {
    size_t frames = 0;
    size_t landmarks = 0;
    size_t observations = 0;
  };
  MapCounts WriteMap(const std::string& path) const;
  const VoReport& report() const { return report_; }
  const VoOptions& options() const { return options_; }

  // world_from_cam of every tracked frame / of the keyframes, for trajectory.tum/keyframes.tum.
  std::vector<StampedPose> Trajectory() const;
  std::vector<StampedPose> KeyframeTrajectory() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  VoOptions options_;
  VoReport report_;
};

}  // namespace pavemap
