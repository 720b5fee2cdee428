#pragma once

// The map stage's rig stereo: the dense stereo of a keyframe's own left/right pair, refined,
// as depth, confidence and normals. It depends on the keyframe's images alone, not on its
// pose (motion stereo and the fusion need the optimised pose; this does not), so it can be
// computed before the poses are final.
//
// RigStereoPrefetch does that while the BA stage runs: its solve is single-threaded (the
// deterministic Ceres solve), so one core is idle for seconds. `pavemap reconstruct` queues
// the VO's keyframes when the BA starts, stops the prefetch when the map stage starts, and
// the map stage reads those keyframes' results back instead of matching them again. The
// results are those of ComputeRigStereo either way, so the map does not depend on it.

#include <opencv2/core/mat.hpp>

#include <cstdint>
#include <memory>
#include <string>

#include "pipelines/pipeline_config.h"

namespace pavemap {

class StereoMatcher;

struct RigStereo {
  bool ok = false;  // false: the pair could not be matched (`failure` says why)
  std::string failure;
  cv::Mat depth_m;        // CV_32F metres along the optical axis, from the refined disparity
  cv::Mat confidence;     // CV_32F in [0, 1]
  cv::Mat normal_in_cam;  // CV_32FC3, full size (computed at mapping.fusion.normal_downsample)
  double ms = 0.0;        // the time it took (on the thread that computed it)
};

// The rig stereo of one keyframe pair, with the map stage's stereo, refinement and normal
// options from `config`.
RigStereo ComputeRigStereo(const StereoMatcher& matcher, const cv::Mat& left_gray,
                           const cv::Mat& right_gray, const PipelineConfig& config);

// What the prefetch may hold: `max_bytes` in a file on disk, 64 MiB when its results take
// memory (no file, or a file on a RAM-backed file system).
uint64_t RigStereoPrefetchBudget(bool results_take_memory, uint64_t max_bytes);

class RigStereoPrefetch {
 public:
  // Starts one background thread that computes the rig stereo of the keyframes given to Add
  // (frame indices, in the order the map stage fuses them), in that order, until Stop() or
  // `max_bytes` of results (a bound on the disk it takes). The results go to an unlinked
  // temporary file (SpillFile), so they do not add to the process's memory; when no file can
  // be written, or the file lies in RAM (a tmpfs $TMPDIR), the prefetch ends at a small
  // budget instead (RigStereoPrefetchBudget). The thread runs at
  // idle priority (SCHED_IDLE) and its OpenCV loops run inline (see the .cc), so it takes
  // the core the stage beside it leaves idle. A frame that cannot be read, or any other
  // error, simply ends the prefetch: the map stage computes (and reports) those keyframes.
  RigStereoPrefetch(std::string flight_dir, PipelineConfig config, uint64_t max_bytes);
  ~RigStereoPrefetch();  // Stop()
  RigStereoPrefetch(const RigStereoPrefetch&) = delete;
  RigStereoPrefetch& operator=(const RigStereoPrefetch&) = delete;

  // Queues the keyframe at `frame_index` (ignored once the prefetch has ended).
  void Add(int frame_index);
  // Lets the keyframe in progress finish and ends the thread. Idempotent.
  void Stop();
  // Waits until every queued keyframe is done or the prefetch has ended.
  void Wait() const;
  // The result for the keyframe at `frame_index`, if it was prefetched. Thread-safe.
  bool Get(int frame_index, RigStereo* out) const;
  // Keyframes prefetched so far, and their summed compute time.
  int num_prefetched() const;
  double prefetch_ms() const;

 private:
  struct State;
  std::unique_ptr<State> state_;
};

}  // namespace pavemap
