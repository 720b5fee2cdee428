#include "vo/stereo_odometry.h"

#include <ceres/ceres.h>
#include <glog/logging.h>

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <functional>
#include <map>
#include <nlohmann/json.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/core/eigen.hpp>
#include <opencv2/core/utility.hpp>
#include <opencv2/video/tracking.hpp>
#include <ostream>
#include <stdexcept>
#include <string>
#include <time.h>
#include <type_traits>

#include "ba/cost_functions.h"
#include "ba/normal_weight.h"
#include "ba/pose_parameterization.h"
#include "ba/sparse_map_io.h"
#include "core/timer.h"
#include "features/orb_extractor.h"
#include "features/stereo_matcher.h"
#include "vo/frame_record_store.h"
#include "vo/pose_optimizer.h"
#include "vo/spill_file.h"

namespace pavemap {

const char* ToString(TrackingLossReason reason) {
  switch (reason) {
    case TrackingLossReason::kTooFewFeatures:
      return "too_few_features";
    case TrackingLossReason::kTooFewMatches:
      return "too_few_matches";
    case TrackingLossReason::kTooFewInliers:
      return "too_few_inliers";
  }
  return "unknown";
}

namespace {

using Descriptor = std::array<unsigned char, 32>;

constexpr double kGridCellPx = 20.0;

// The search grid's cell lists, kept per thread from frame to frame (refilled, not
// reallocated: ~1000 allocations per frame fewer, measured when all threads shared one malloc
// arena; results/vo_speed.md).
std::vector<std::vector<int>>& GridCells() {
  thread_local std::vector<std::vector<int>> cells;
  return cells;
}

// The current frame's features, stereo matches and search grid.
struct Frame {
  FeatureSet left;
  std::vector<float> u_right;
  int stereo_points = 0;
  int grid_cols = 0;
  int grid_rows = 0;
  std::vector<std::vector<int>>& grid = GridCells();

  void BuildGrid(int width, int height) {
    grid_cols = static_cast<int>(std::ceil(width / kGridCellPx));
    grid_rows = static_cast<int>(std::ceil(height / kGridCellPx));
    grid.resize(grid_cols * grid_rows);
    for (std::vector<int>& cell : grid) cell.clear();
    for (int i = 0; i < left.size(); ++i) {
      const cv::Point2f& p = left.keypoints[i].pt;
      const int gx = std::min(grid_cols - 1, std::max(0, static_cast<int>(p.x / kGridCellPx)));
      const int gy = std::min(grid_rows - 1, std::max(0, static_cast<int>(p.y / kGridCellPx)));
      grid[gy * grid_cols + gx].push_back(i);
    }
  }
};

// One keyframe feature as the local BA and map.bin read it: the keypoint's position and
// pyramid level, its right-image u (-1: none) and its landmark (-1: none). 20 bytes, against a
// cv::KeyPoint's 28 plus the separate arrays; the spill file holds these records as they are.
struct KeyframeFeature {
  float x = 0.0f;
  float y = 0.0f;
  float u_right = -1.0f;
  int32_t landmark = -1;
  int32_t octave = 0;
};
static_assert(sizeof(KeyframeFeature) == 20 && std::is_trivially_copyable<KeyframeFeature>::value,
              "keyframe features are spilled as bytes");

struct Keyframe {
  int map_frame = -1;  // index into SparseMap::frames
  int num_features = 0;
  // Other keyframes, most shared landmarks first, as of this keyframe's creation. Only the
  // newest keyframe's list is ever read (the local map and the local-BA window start from
  // it), so a spilled keyframe drops it.
  std::vector<int> covisible;
  // No descriptors: matching uses the landmarks' (Landmark::descriptor). Empty while the
  // keyframe is spilled (then its features are in the spill file at spill_offset).
  std::vector<KeyframeFeature> features;
  bool resident = true;
  int64_t spill_offset = -1;  // where its features were last written (-1: never)
  int last_used = 0;          // the number of keyframes when tracking or mapping last read it
};

struct KeyframeObservation {
  int keyframe = -1;
  int feature = -1;
};

struct Landmark {
  Eigen::Vector3d point_in_world = Eigen::Vector3d::Zero();
  bool valid = true;  // false once culled or rejected (then it is released, not spilled)
  Descriptor descriptor{};
  int octave = 0;
  std::vector<KeyframeObservation> observations;
  int created_keyframe = -1;
  int visible = 0;
  int found = 0;
  long local_map_stamp = -1;
  // align_tracked_features: the patch around the first observation, TemplateSide² pixels of
  // pyramid level template_level centred on the observation's (whole) level pixel; empty and
  // -1 without one.
  std::vector<uint8_t> template_patch;
  int template_level = -1;
  // Memory bookkeeping (not spilled): the resident keyframes whose features name this
  // landmark, whether it is listed in Impl::release_candidates, and the last eviction pass
  // that found it in the last frame's matches or among the recent landmarks.
  int resident_refs = 0;
  bool release_candidate = false;
  long pin_stamp = -1;
};

// A spilled landmark's record: this header, then num_observations × {int32 keyframe,
// int32 feature}. Spilled landmarks are valid (invalid ones are released, not kept).
struct SpilledLandmarkHeader {
  double point_in_world[3];
  unsigned char descriptor[32];
  int32_t octave;
  int32_t created_keyframe;
  int32_t visible;
  int32_t found;
  int64_t local_map_stamp;
  int32_t num_observations;
  // -1: no template; else its level, and the record ends with its TemplateSide² bytes.
  int32_t template_level;
};
static_assert(sizeof(SpilledLandmarkHeader) == 88 &&
                  std::is_trivially_copyable<SpilledLandmarkHeader>::value,
              "spilled landmarks are written as bytes");
static_assert(sizeof(KeyframeObservation) == 8 &&
                  std::is_trivially_copyable<KeyframeObservation>::value,
              "spilled observations are written as bytes");

// Landmarks in memory, in slots whose addresses never change (the local BA holds pointers
// to their positions while it pages keyframes in). Released slots are reused.
class LandmarkPool {
 public:
  int Allocate() {
    if (!free_.empty()) {
      const int slot = free_.back();
      free_.pop_back();
      return slot;
    }
    if (size_ % kChunk == 0) chunks_.push_back(std::make_unique<Landmark[]>(kChunk));
    return size_++;
  }
  // Frees the slot's observation list and makes the slot reusable.
  void Release(int slot) {
    (*this)[slot] = Landmark();
    free_.push_back(slot);
  }
  Landmark& operator[](int slot) { return chunks_[slot >> kShift][slot & (kChunk - 1)]; }
  const Landmark& operator[](int slot) const { return chunks_[slot >> kShift][slot & (kChunk - 1)]; }
  int in_use() const { return size_ - static_cast<int>(free_.size()); }
  int slots() const { return size_; }

 private:
  static constexpr int kShift = 10;
  static constexpr int kChunk = 1 << kShift;
  std::vector<std::unique_ptr<Landmark[]>> chunks_;
  std::vector<int> free_;
  int size_ = 0;
};

// A landmark template's side, pixels: the alignment window plus the margin that the
// optical flow's image derivatives (Scharr, 1 px) and interpolation (1 px) reach beyond it.
int TemplateSide(int half_window) { return 2 * (half_window + 2) + 1; }

// Where a landmark is (Impl::landmark_where): >= 0 a pool slot, kLandmarkReleased (culled,
// nothing kept), <= -2 spilled at file offset -2 - value.
constexpr int64_t kLandmarkReleased = -1;
int64_t SpilledAt(uint64_t offset) { return -2 - static_cast<int64_t>(offset); }
uint64_t SpillOffset(int64_t where) { return static_cast<uint64_t>(-2 - where); }

// One tracked (non-keyframe) observation kept for the full BA's frame refinement. Every
// tracked frame adds several hundred, for the whole flight, so it is stored compactly: the
// measurement comes from float keypoints and a float u_right, so floats lose nothing
// (20 bytes instead of 48 with an Eigen::Vector3d).
struct FrameObservation {
  int32_t landmark = -1;
  float u_left = 0.0f, v = 0.0f, u_right = -1.0f;
  int8_t octave = 0;
  bool has_right = true;

  Eigen::Vector3d Measurement() const { return Eigen::Vector3d(u_left, v, u_right); }
};

struct Match {
  int feature = -1;
  int landmark = -1;
  int distance = 0;
};

Rigid3d ScaleMotion(const Rigid3d& motion, double factor) {
  const Eigen::AngleAxisd angle_axis(motion.rotation);
  return Rigid3d(Eigen::Quaterniond(Eigen::AngleAxisd(angle_axis.angle() * factor, angle_axis.axis())),
                 motion.translation * factor);
}

// Process CPU time in ms (all threads: OpenCV may parallelise inside a step).
double ProcessCpuMs() {
  timespec now;
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &now);
  return now.tv_sec * 1e3 + now.tv_nsec * 1e-6;
}

// CPU time of the calling thread in ms (a prefetch thread's step, beside the tracking thread).
double ThreadCpuMs() {
  timespec now;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &now);
  return now.tv_sec * 1e3 + now.tv_nsec * 1e-6;
}

// Throws std::invalid_argument unless the images are CV_8UC1 of the rig's size and the
// disparity prior is empty or CV_32FC1 of that size.
void CheckFrameInput(const StereoRig& rig, const VoFrameInput& input) {
  if (input.left_gray.type() != CV_8UC1 || input.right_gray.type() != CV_8UC1 ||
      input.left_gray.cols != rig.width || input.left_gray.rows != rig.height ||
      input.right_gray.size() != input.left_gray.size()) {
    throw std::invalid_argument("StereoOdometry::Track: frame " +
                                std::to_string(input.frame_index) +
                                ": expected two CV_8UC1 images of the calibrated size " +
                                std::to_string(rig.width) + "x" + std::to_string(rig.height));
  }
  if (!input.disparity.empty() &&
      (input.disparity.type() != CV_32FC1 || input.disparity.size() != input.left_gray.size())) {
    throw std::invalid_argument("StereoOdometry::Track: frame " +
                                std::to_string(input.frame_index) +
                                ": the disparity prior must be CV_32FC1 of the image size");
  }
}

// Wall and CPU stopwatch of one step of the tracking thread. Its CPU is the thread's own:
// tracking and local mapping are single-threaded, and the process CPU would also count the
// prefetch threads working beside it.
class StepTimer {
 public:
  StepTimer() { Restart(); }
  void Restart() {
    wall_.Restart();
    cpu_start_ms_ = ThreadCpuMs();
  }
  double WallMs() const { return wall_.ElapsedMs(); }
  double CpuMs() const { return ThreadCpuMs() - cpu_start_ms_; }

 private:
  Timer wall_;
  double cpu_start_ms_ = 0.0;
};

double Percentile(std::vector<double> values, double fraction) {
  if (values.empty()) return 0.0;
  std::sort(values.begin(), values.end());
  const double position = fraction * (values.size() - 1);
  const size_t low = static_cast<size_t>(std::floor(position));
  const size_t high = std::min(values.size() - 1, low + 1);
  return values[low] + (position - low) * (values[high] - values[low]);
}

}  // namespace

struct StereoOdometry::Impl {
  Impl(const StereoRig& rig_in, const VoOptions& options_in, const VoSpillOptions& spill_in,
       VoReport* report_in)
      : rig(rig_in),
        options(options_in),
        spill_options(spill_in),
        report(report_in),
        front_end(rig_in, options_in),
        spill(spill_in.buffer_bytes) {
    map.rig = rig;
    pose_options.rounds = options.pose_rounds;
    pose_options.iterations_per_round = options.pose_iterations;
    pose_options.chi2_stereo = options.chi2_stereo;
    pose_options.chi2_mono = options.chi2_mono;
    pose_options.disparity_weight = options.stereo_disparity_weight;
    pose_options.scale_factor = options.features.scale_factor;
    pose_options.normal_weight = options.normal_weight;
    pose_options.normal_huber = options.normal_huber;
    normal_weight = options.normal_weight;
    report->normal_weight = normal_weight;
  }

  bool Track(const VoFrameInput& input);

  // Steps of Track.
  std::vector<int> LocalMapLandmarks();
  std::vector<Match> MatchByProjection(const Frame& frame, const std::vector<int>& landmarks,
                                       const Rigid3d& cam_from_world, double radius_px,
                                       bool count_visible);
  bool EstimateByPnp(const Frame& frame, const std::vector<int>& landmarks,
                     Rigid3d* cam_from_world) const;
  // align_tracked_features: moves each matched keypoint (and its right-image u by the same
  // shift, the disparity being that of the same surface point) to where its landmark's
  // template aligns, at the template's level. Returns how many moved.
  int AlignToTemplates(const std::vector<Match>& matches, Frame* frame);
  // One optical-flow call for matches whose templates are all of `level` and fit one mosaic.
  int AlignBatch(const std::vector<Match>& batch, int level, Frame* frame);
  // Stores the patch around `keypoint` (a whole pixel of its level) as the landmark's template.
  void CopyTemplate(const FeatureSet& features, const cv::KeyPoint& keypoint,
                    Landmark* landmark) const;
  void InitializeMap(const Frame& frame, const VoFrameInput& input, const Rigid3d& cam_from_world);
  int AddMapFrame(const VoFrameInput& input, const Rigid3d& cam_from_world);
  bool NeedKeyframe(const Rigid3d& cam_from_world, int num_tracked) const;
  void CreateKeyframe(const Frame& frame, int map_frame, const std::vector<int>& feature_landmark);
  // A keyframe's ground, measured: initialises n_w (the first valid one) and counts it toward
  // the n_w window.
  void CountKeyframeGround(const FrameGroundNormal& ground,
                           const Eigen::Quaterniond& world_from_cam_rotation);
  void SetGround(int frame_index, const FrameGroundNormal& ground);
  void UpdateCovisibility(int keyframe);
  void LocalBundleAdjustment(int keyframe);
  // kAuto: λ from the residuals of the newest keyframes against the held n_w.
  void UpdateNormalWeight();
  void CullLandmarks();
  void InvalidateLandmark(int landmark);
  void HandleLoss(const Frame& frame, const VoFrameInput& input, TrackingLossReason reason,
                  VoFrameStats* stats);
  void CloseGap(bool reinitialized);
  void UpdateMotion(const Rigid3d& cam_from_world, double timestamp_s);

  // Memory (docs/vo.md "Memory"). Every landmark a resident keyframe names is resident, so
  // tracking and local mapping reach landmarks only through TouchKeyframe and Lm.
  // The landmark (read back from the spill file if it was spilled).
  Landmark& Lm(int id);
  // A landmark known to be resident (the local map's); throws std::logic_error otherwise.
  const Landmark& ResidentLm(int id) const;
  bool LandmarkValid(int id) const;
  int NewLandmark();
  // Keyframe k with its features in memory (read back if spilled), stamped as used now.
  Keyframe& TouchKeyframe(int k);
  // A resident keyframe stopped naming landmark id (or released it): once no resident
  // keyframe names it, the next eviction pass spills or releases it.
  void DropLandmarkRef(int id);
  void MarkReleaseCandidate(int id);
  void SpillKeyframe(int k);
  void SpillLandmark(int id);
  // After each keyframe: spills the keyframes not used for spill_options.resident_keyframes
  // keyframes (never the newest), then the landmarks no resident keyframe names that are not
  // among the last frame's matches or the recent landmarks; releases culled landmarks.
  void EvictUntouched();
  void UpdateSpillStats();
  // Export readers (no paging): a keyframe's features, a valid landmark's position.
  const std::vector<KeyframeFeature>& KeyframeFeatures(int k,
                                                       std::vector<KeyframeFeature>* scratch) const;
  Eigen::Vector3d LandmarkPoint(int id) const;

  void RebuildMapCache() const;
  // new_id[landmark] = its id in map.bin (-1: culled, not exported); returns how many are.
  size_t ExportIds(std::vector<int>* new_id) const;
  // map() without its observations, and ExportIds' new_id.
  SparseMap MapHead(std::vector<int>* new_id) const;
  // map()'s observations in order (frame by frame), without building them all at once.
  void ForEachObservation(const std::vector<int>& new_id,
                          const std::function<void(const StereoObservation&)>& visit) const;

  const StereoRig rig;
  const VoOptions options;
  const VoSpillOptions spill_options;
  VoReport* report;
  VoFrontEnd front_end;
  PoseOptimizerOptions pose_options;

  SparseMap map;  // frames and n_w (landmarks and observations built on demand)
  std::vector<Keyframe> keyframes;
  LandmarkPool landmark_pool;
  std::vector<int64_t> landmark_where;  // per landmark id: its slot, released or spilled
  std::vector<int> resident_keyframe_ids;
  std::vector<int> release_candidates;  // landmark ids; see EvictUntouched
  long eviction_pass = 0;
  // Spilled keyframe features and landmarks.
  SpillFile spill;
  // Per map frame, spilled to a temporary file (they are most of a long flight's memory).
  FrameRecordStore<FrameObservation> frame_observations;
  std::vector<int> recent_landmarks;

  bool has_map = false;
  long frame_counter = 0;
  Rigid3d last_cam_from_world;
  double last_timestamp_s = 0.0;
  Rigid3d velocity;  // cam_k_from_cam_(k-1)
  double velocity_dt_s = 0.0;
  bool velocity_valid = false;
  bool has_last_pose = false;
  int last_keyframe = -1;
  int frames_since_keyframe = 0;
  int reference_tracked = 0;  // landmarks tracked by the last keyframe
  std::vector<int> last_frame_landmarks;

  bool normal_initialized = false;
  bool normal_fixed = false;
  int normal_keyframes = 0;
  // Keyframes made without their ground (VoFrameInput: not measured), by map frame: their
  // world_from_cam rotation then, with which SetGround counts them as CreateKeyframe would
  // have.
  std::map<int, Eigen::Quaterniond> unmeasured_keyframe_rotations;
  // λ in use (options.normal_weight until a kAuto estimate replaces it).
  double normal_weight = 0.0;

  bool lost = false;
  int lost_frames = 0;
  TrackingGap current_gap;

  mutable bool map_dirty = true;
  mutable SparseMap map_cache;
};

void VoSpillOptions::Check() const {
  if (resident_keyframes < 0) {
    throw std::invalid_argument("field 'resident_keyframes': expected >= 0 (0: keep all)");
  }
  if (buffer_bytes == 0) throw std::invalid_argument("field 'buffer_bytes': expected > 0");
}

StereoOdometry::StereoOdometry(const StereoRig& rig, const VoOptions& options,
                               const VoSpillOptions& spill)
    : options_(options) {
  rig.Check();
  options.Check();
  spill.Check();
  impl_ = std::make_unique<Impl>(rig, options, spill, &report_);
}

StereoOdometry::~StereoOdometry() = default;

bool StereoOdometry::Track(const VoFrameInput& input) { return impl_->Track(input); }

void StereoOdometry::SetGround(int frame_index, const FrameGroundNormal& ground) {
  impl_->SetGround(frame_index, ground);
}

void StereoOdometry::Reserve(int num_frames) {
  if (num_frames <= 0) return;
  impl_->map.frames.reserve(num_frames);
  impl_->frame_observations.ReserveFrames(num_frames);
  report_.frames.reserve(num_frames);
}

const SparseMap& StereoOdometry::map() const {
  impl_->RebuildMapCache();
  return impl_->map_cache;
}

StereoOdometry::MapCounts StereoOdometry::WriteMap(const std::string& path) const {
  const Impl& impl = *impl_;
  std::vector<int> new_id;
  MapCounts counts;
  counts.frames = impl.map.frames.size();
  counts.landmarks = impl.ExportIds(&new_id);
  // Two passes over the records (count, then write): the file's header comes first.
  impl.ForEachObservation(new_id, [&counts](const StereoObservation&) { ++counts.observations; });
  // The frames, rig and n_w straight from the tracker (impl.map holds no landmarks), the
  // landmarks one at a time from memory or the spill file.
  size_t next_id = 0;
  SparseMapWriter writer(
      path, impl.map, counts.landmarks,
      [&]() {
        while (new_id[next_id] < 0) ++next_id;
        MapLandmark landmark;
        landmark.point_in_world = impl.LandmarkPoint(static_cast<int>(next_id++));
        return landmark;
      },
      counts.observations);
  impl.ForEachObservation(new_id,
                          [&writer](const StereoObservation& observation) { writer.Add(observation); });
  writer.Commit();
  return counts;
}

std::vector<StampedPose> StereoOdometry::Trajectory() const {
  std::vector<StampedPose> poses;
  for (const MapFrame& frame : impl_->map.frames) {
    poses.push_back({frame.timestamp_s, frame.cam_from_world.Inverse()});
  }
  return poses;
}

std::vector<StampedPose> StereoOdometry::KeyframeTrajectory() const {
  std::vector<StampedPose> poses;
  for (const MapFrame& frame : impl_->map.frames) {
    if (frame.is_keyframe) poses.push_back({frame.timestamp_s, frame.cam_from_world.Inverse()});
  }
  return poses;
}

VoFrontEnd::VoFrontEnd(const StereoRig& rig, const VoOptions& options)
    : rig_(rig),
      stereo_options_(options.stereo),
      extractor_(options.features),
      keep_pyramid_(options.align_tracked_features) {
  rig.Check();
  options.Check();
}

VoFrameFeatures VoFrontEnd::Compute(const VoFrameInput& input, bool parallel) const {
  CheckFrameInput(rig_, input);
  const Timer wall;
  const double cpu_start_ms = parallel ? ProcessCpuMs() : ThreadCpuMs();
  VoFrameFeatures features;
  FeatureSet right;
  if (parallel) {
    // The two images are independent: extract them side by side (same result as in turn).
    cv::parallel_for_(cv::Range(0, 2), [&](const cv::Range& range) {
      for (int view = range.start; view < range.end; ++view) {
        extractor_.Extract(view == 0 ? input.left_gray : input.right_gray,
                           view == 0 ? &features.left : &right);
      }
    });
  } else {
    extractor_.Extract(input.left_gray, &features.left);
    extractor_.Extract(input.right_gray, &right);
  }
  features.stereo_points = MatchStereo(features.left, right, input.disparity, rig_,
                                       stereo_options_, &features.u_right)
                               .accepted;
  // A prefetched frame waits in a queue: keep only what tracking reads (the left level
  // images only when tracking aligns features to landmark templates).
  if (!keep_pyramid_) features.left.pyramid.clear();
  features.wall_ms = wall.ElapsedMs();
  features.cpu_ms = (parallel ? ProcessCpuMs() : ThreadCpuMs()) - cpu_start_ms;
  return features;
}

bool StereoOdometry::Impl::Track(const VoFrameInput& input) {
  CheckFrameInput(rig, input);
  ++frame_counter;
  map_dirty = true;
  VoFrameStats stats;
  stats.frame_index = input.frame_index;
  stats.timestamp_s = input.timestamp_s;

  Frame frame;
  if (input.features) {
    // Prefetched by RunVo from the same input: the same features as computing them here.
    frame.left.keypoints = input.features->left.keypoints;
    frame.left.descriptors = input.features->left.descriptors;
    frame.left.pyramid = input.features->left.pyramid;
    frame.left.level_scale = input.features->left.level_scale;
    frame.left.level_pixel_scale = input.features->left.level_pixel_scale;
    frame.u_right = input.features->u_right;
    frame.stereo_points = input.features->stereo_points;
    stats.features_ms = input.features->wall_ms;
    stats.features_cpu_ms = input.features->cpu_ms;
  } else {
    VoFrameFeatures features = front_end.Compute(input, /*parallel=*/true);
    frame.left = std::move(features.left);
    frame.u_right = std::move(features.u_right);
    frame.stereo_points = features.stereo_points;
    stats.features_ms = features.wall_ms;
    stats.features_cpu_ms = features.cpu_ms;
  }
  StepTimer timer;
  frame.BuildGrid(rig.width, rig.height);
  stats.features = frame.left.size();
  stats.stereo_points = frame.stereo_points;

  if (!has_map) {
    if (frame.stereo_points >= options.min_init_stereo_points) {
      // World frame = the first tracked camera.
      InitializeMap(frame, input, Rigid3d());
      stats.tracked = true;
      stats.keyframe = true;
      stats.inliers = frame.stereo_points;
      if (lost) CloseGap(true);
      stats.mapping_ms = timer.WallMs();
      stats.mapping_cpu_ms = timer.CpuMs();
      report->frames.push_back(stats);
      return true;
    }
    HandleLoss(frame, input, TrackingLossReason::kTooFewFeatures, &stats);
    report->frames.push_back(stats);
    return false;
  }

  // Motion-model prediction, scaled to the time step (dropped frames widen it).
  Rigid3d predicted = last_cam_from_world;
  const double dt = input.timestamp_s - last_timestamp_s;
  if (velocity_valid && velocity_dt_s > 0.0 && dt > 0.0) {
    predicted = ScaleMotion(velocity, dt / velocity_dt_s) * last_cam_from_world;
  }
  const bool prediction_trusted = velocity_valid && !lost;

  if (frame.left.size() < options.min_tracking_inliers) {
    stats.tracking_ms = timer.WallMs();
    stats.tracking_cpu_ms = timer.CpuMs();
    HandleLoss(frame, input, TrackingLossReason::kTooFewFeatures, &stats);
    report->frames.push_back(stats);
    return stats.tracked;
  }

  const std::vector<int> local_landmarks = LocalMapLandmarks();
  std::vector<Match> matches = MatchByProjection(
      frame, local_landmarks, predicted,
      prediction_trusted ? options.search_radius_px : options.wide_search_radius_px, true);
  Rigid3d cam_from_world = predicted;
  if (static_cast<int>(matches.size()) < options.min_matches_without_pnp) {
    Rigid3d pnp_pose;
    if (EstimateByPnp(frame, local_landmarks, &pnp_pose)) {
      std::vector<Match> pnp_matches = MatchByProjection(frame, local_landmarks, pnp_pose,
                                                         options.wide_search_radius_px, false);
      if (pnp_matches.size() > matches.size()) {
        matches = std::move(pnp_matches);
        cam_from_world = pnp_pose;
        stats.used_pnp = true;
      }
    }
  }
  stats.matches = static_cast<int>(matches.size());
  if (static_cast<int>(matches.size()) < options.min_tracking_inliers) {
    stats.tracking_ms = timer.WallMs();
    stats.tracking_cpu_ms = timer.CpuMs();
    HandleLoss(frame, input, TrackingLossReason::kTooFewMatches, &stats);
    report->frames.push_back(stats);
    return stats.tracked;
  }

  if (options.align_tracked_features) stats.aligned = AlignToTemplates(matches, &frame);
  std::vector<PoseObservation> observations(matches.size());
  for (size_t i = 0; i < matches.size(); ++i) {
    const cv::KeyPoint& keypoint = frame.left.keypoints[matches[i].feature];
    const float u_right = frame.u_right[matches[i].feature];
    observations[i].point_in_world = Lm(matches[i].landmark).point_in_world;
    observations[i].measurement = Eigen::Vector3d(keypoint.pt.x, keypoint.pt.y, u_right);
    observations[i].has_right = u_right >= 0.0f;
    observations[i].octave = keypoint.octave;
  }
  std::vector<bool> inliers;
  const bool normal_usable = normal_initialized && input.ground.valid;
  const PoseOptimizationResult result =
      OptimizePose(rig, observations, normal_usable ? &input.ground : nullptr, map.normal_in_world,
                   pose_options, &cam_from_world, &inliers);
  stats.inliers = result.num_inliers;
  stats.used_normal = result.used_normal;
  if (result.num_inliers < options.min_tracking_inliers || !cam_from_world.translation.allFinite()) {
    stats.tracking_ms = timer.WallMs();
    stats.tracking_cpu_ms = timer.CpuMs();
    HandleLoss(frame, input, TrackingLossReason::kTooFewInliers, &stats);
    report->frames.push_back(stats);
    return stats.tracked;
  }

  // Tracked.
  if (lost) CloseGap(false);
  const int map_frame = AddMapFrame(input, cam_from_world);
  std::vector<int> feature_landmark(frame.left.size(), -1);
  last_frame_landmarks.clear();
  for (size_t i = 0; i < matches.size(); ++i) {
    if (!inliers[i]) continue;
    feature_landmark[matches[i].feature] = matches[i].landmark;
    ++Lm(matches[i].landmark).found;
    last_frame_landmarks.push_back(matches[i].landmark);
    if (options.record_frame_observations) {
      const Eigen::Vector3d& measurement = observations[i].measurement;
      frame_observations.Append({matches[i].landmark, static_cast<float>(measurement.x()),
                                 static_cast<float>(measurement.y()),
                                 static_cast<float>(measurement.z()),
                                 static_cast<int8_t>(observations[i].octave),
                                 observations[i].has_right});
    }
  }
  UpdateMotion(cam_from_world, input.timestamp_s);
  ++frames_since_keyframe;
  stats.tracked = true;
  stats.tracking_ms = timer.WallMs();
  stats.tracking_cpu_ms = timer.CpuMs();
  timer.Restart();

  if (reference_tracked == 0) reference_tracked = result.num_inliers;
  if (NeedKeyframe(cam_from_world, result.num_inliers) &&
      frame.stereo_points >= options.min_tracking_inliers) {
    CreateKeyframe(frame, map_frame, feature_landmark);
    LocalBundleAdjustment(static_cast<int>(keyframes.size()) - 1);
    CullLandmarks();
    EvictUntouched();
    // The local BA moved the keyframe: continue from its refined pose.
    last_cam_from_world = map.frames[map_frame].cam_from_world;
    stats.keyframe = true;
  }
  stats.mapping_ms = timer.WallMs();
  stats.mapping_cpu_ms = timer.CpuMs();
  report->frames.push_back(stats);
  return true;
}

void StereoOdometry::Impl::UpdateMotion(const Rigid3d& cam_from_world, double timestamp_s) {
  if (has_last_pose && timestamp_s > last_timestamp_s) {
    velocity = cam_from_world * last_cam_from_world.Inverse();
    velocity_dt_s = timestamp_s - last_timestamp_s;
    velocity_valid = true;
  }
  last_cam_from_world = cam_from_world;
  last_timestamp_s = timestamp_s;
  has_last_pose = true;
}

int StereoOdometry::Impl::AddMapFrame(const VoFrameInput& input, const Rigid3d& cam_from_world) {
  MapFrame map_frame;
  map_frame.frame_index = input.frame_index;
  map_frame.timestamp_s = input.timestamp_s;
  map_frame.cam_from_world = cam_from_world;
  map_frame.ground = input.ground;
  if (map_frame.ground.valid) map_frame.ground.normal_in_cam.normalize();
  map.frames.push_back(map_frame);
  frame_observations.AddFrame();
  return static_cast<int>(map.frames.size()) - 1;
}

void StereoOdometry::Impl::InitializeMap(const Frame& frame, const VoFrameInput& input,
                                         const Rigid3d& cam_from_world) {
  const int map_frame = AddMapFrame(input, cam_from_world);
  CreateKeyframe(frame, map_frame, std::vector<int>(frame.left.size(), -1));
  has_map = true;
  last_frame_landmarks.clear();
  for (const KeyframeFeature& feature : keyframes.back().features) {
    if (feature.landmark >= 0) last_frame_landmarks.push_back(feature.landmark);
  }
  last_cam_from_world = cam_from_world;
  last_timestamp_s = input.timestamp_s;
  has_last_pose = true;
}

std::vector<int> StereoOdometry::Impl::LocalMapLandmarks() {
  std::vector<int> local_keyframes;
  if (last_keyframe >= 0) {
    local_keyframes.push_back(last_keyframe);
    for (int other : keyframes[last_keyframe].covisible) {
      if (static_cast<int>(local_keyframes.size()) >= options.local_map_keyframes) break;
      local_keyframes.push_back(other);
    }
  }
  std::vector<int> result;
  auto add = [&](int id) {
    if (id < 0 || !LandmarkValid(id)) return;
    Landmark& landmark = Lm(id);
    if (landmark.local_map_stamp == frame_counter) return;
    landmark.local_map_stamp = frame_counter;
    result.push_back(id);
  };
  for (int id : last_frame_landmarks) add(id);
  for (int keyframe : local_keyframes) {
    for (const KeyframeFeature& feature : TouchKeyframe(keyframe).features) add(feature.landmark);
  }
  return result;
}

std::vector<Match> StereoOdometry::Impl::MatchByProjection(const Frame& frame,
                                                           const std::vector<int>& candidates,
                                                           const Rigid3d& cam_from_world,
                                                           double radius_px, bool count_visible) {
  std::vector<Match> best_for_feature(frame.left.size());
  const double scale_factor = options.features.scale_factor;
  for (int id : candidates) {
    Landmark& landmark = Lm(id);
    const Eigen::Vector3d point_in_cam = cam_from_world * landmark.point_in_world;
    if (point_in_cam.z() < 0.05) continue;
    const Eigen::Vector3d projected = rig.ProjectStereo(point_in_cam);
    if (projected.x() < 0 || projected.y() < 0 || projected.x() >= rig.width ||
        projected.y() >= rig.height) {
      continue;
    }
    if (count_visible) ++landmark.visible;
    const double radius = radius_px * std::pow(scale_factor, landmark.octave);
    const int gx0 = std::max(0, static_cast<int>((projected.x() - radius) / kGridCellPx));
    const int gx1 =
        std::min(frame.grid_cols - 1, static_cast<int>((projected.x() + radius) / kGridCellPx));
    const int gy0 = std::max(0, static_cast<int>((projected.y() - radius) / kGridCellPx));
    const int gy1 =
        std::min(frame.grid_rows - 1, static_cast<int>((projected.y() + radius) / kGridCellPx));
    int best_distance = 257;
    int second_distance = 257;
    int best_feature = -1;
    const double radius_squared = radius * radius;
    for (int gy = gy0; gy <= gy1; ++gy) {
      for (int gx = gx0; gx <= gx1; ++gx) {
        for (int feature : frame.grid[gy * frame.grid_cols + gx]) {
          const cv::KeyPoint& keypoint = frame.left.keypoints[feature];
          if (std::abs(keypoint.octave - landmark.octave) > 1) continue;
          const double du = keypoint.pt.x - projected.x();
          const double dv = keypoint.pt.y - projected.y();
          if (du * du + dv * dv > radius_squared) continue;
          const float u_right = frame.u_right[feature];
          if (u_right >= 0.0f && std::fabs(u_right - projected.z()) > radius) continue;
          const int distance = DescriptorDistance(landmark.descriptor.data(),
                                                  frame.left.descriptors.ptr<unsigned char>(feature));
          if (distance < best_distance) {
            second_distance = best_distance;
            best_distance = distance;
            best_feature = feature;
          } else if (distance < second_distance) {
            second_distance = distance;
          }
        }
      }
    }
    if (best_feature < 0 || best_distance > options.max_match_distance) continue;
    if (best_distance > options.match_ratio * second_distance) continue;
    Match& slot = best_for_feature[best_feature];
    if (slot.landmark < 0 || best_distance < slot.distance) {
      slot = {best_feature, id, best_distance};
    }
  }
  std::vector<Match> matches;
  for (const Match& match : best_for_feature) {
    if (match.landmark >= 0) matches.push_back(match);
  }
  return matches;
}

bool StereoOdometry::Impl::EstimateByPnp(const Frame& frame, const std::vector<int>& candidates,
                                         Rigid3d* cam_from_world) const {
  // Descriptor matching without a position prior, best against second best.
  std::vector<cv::Point3f> object_points;
  std::vector<cv::Point2f> image_points;
  std::vector<int> best_for_feature(frame.left.size(), -1);
  std::vector<int> best_distance(frame.left.size(), 257);
  for (int id : candidates) {
    const Landmark& landmark = ResidentLm(id);
    int best = 257;
    int second = 257;
    int best_feature = -1;
    for (int feature = 0; feature < frame.left.size(); ++feature) {
      const int distance = DescriptorDistance(landmark.descriptor.data(),
                                              frame.left.descriptors.ptr<unsigned char>(feature));
      if (distance < best) {
        second = best;
        best = distance;
        best_feature = feature;
      } else if (distance < second) {
        second = distance;
      }
    }
    if (best_feature < 0 || best > options.max_match_distance - 10 || best > 0.8 * second) continue;
    if (best < best_distance[best_feature]) {
      best_distance[best_feature] = best;
      best_for_feature[best_feature] = id;
    }
  }
  for (int feature = 0; feature < frame.left.size(); ++feature) {
    const int id = best_for_feature[feature];
    if (id < 0) continue;
    const Eigen::Vector3d& point = ResidentLm(id).point_in_world;
    object_points.emplace_back(static_cast<float>(point.x()), static_cast<float>(point.y()),
                               static_cast<float>(point.z()));
    image_points.push_back(frame.left.keypoints[feature].pt);
  }
  if (static_cast<int>(object_points.size()) < std::max(6, options.min_tracking_inliers)) {
    return false;
  }
  const cv::Matx33d camera_matrix(rig.fx, 0, rig.cx, 0, rig.fy, rig.cy, 0, 0, 1);
  cv::Mat rvec;
  cv::Mat tvec;
  std::vector<int> inliers;
  const bool ok = cv::solvePnPRansac(object_points, image_points, camera_matrix, cv::noArray(),
                                     rvec, tvec, false, options.pnp_iterations,
                                     static_cast<float>(options.pnp_reprojection_px), 0.99,
                                     inliers, cv::SOLVEPNP_EPNP);
  if (!ok || static_cast<int>(inliers.size()) < options.min_tracking_inliers) return false;
  cv::Mat rotation_cv;
  cv::Rodrigues(rvec, rotation_cv);
  Eigen::Matrix3d rotation;
  cv::cv2eigen(rotation_cv, rotation);
  Eigen::Vector3d translation(tvec.at<double>(0), tvec.at<double>(1), tvec.at<double>(2));
  if (!rotation.allFinite() || !translation.allFinite()) return false;
  *cam_from_world = Rigid3d(Eigen::Quaterniond(rotation), translation);
  return true;
}

void StereoOdometry::Impl::CopyTemplate(const FeatureSet& features, const cv::KeyPoint& keypoint,
                                        Landmark* landmark) const {
  const int level = keypoint.octave;
  if (level < 0 || level >= static_cast<int>(features.pyramid.size())) return;
  const cv::Mat& image = features.pyramid[level];
  const cv::Point2d at_level = features.ImageToLevel(level, keypoint.pt);
  const int side = TemplateSide(options.alignment_half_window_px);
  const int radius = side / 2;
  const cv::Rect patch(cvRound(at_level.x) - radius, cvRound(at_level.y) - radius, side, side);
  if ((patch & cv::Rect(0, 0, image.cols, image.rows)) != patch) return;
  landmark->template_patch.resize(static_cast<size_t>(side) * side);
  cv::Mat wrapped(side, side, CV_8UC1, landmark->template_patch.data());
  image(patch).copyTo(wrapped);
  landmark->template_level = level;
}

namespace {

// Mean and standard deviation of the `side` x `side` window of `image` at (x0, y0). A loop:
// cv::meanStdDev's per-call setup costs more than the 121 pixels of one window, and tracking
// calls it twice per match.
void WindowMeanAndSigma(const cv::Mat& image, int x0, int y0, int side, double* mean,
                        double* sigma) {
  double sum = 0.0;
  double sum_squares = 0.0;
  for (int y = y0; y < y0 + side; ++y) {
    const uint8_t* row = image.ptr<uint8_t>(y) + x0;
    for (int x = 0; x < side; ++x) {
      sum += row[x];
      sum_squares += static_cast<double>(row[x]) * row[x];
    }
  }
  // As cv::meanStdDev rounds: sums times 1/n.
  const double scale = 1.0 / (static_cast<double>(side) * side);
  *mean = sum * scale;
  *sigma = std::sqrt(std::max(0.0, sum_squares * scale - *mean * *mean));
}

// Writes `patch` into `tile` with the gain and offset that give its central window the mean
// and standard deviation of the image's window around `at`: the optical flow assumes constant
// brightness, and a brightness change (auto-exposure, vignetting as the landmark crosses the
// image) would otherwise pull its answer by a fraction of a pixel.
void MatchGainAndOffset(const cv::Mat& patch, const cv::Mat& image, const cv::Point2f& at,
                        int half_window, cv::Mat tile) {
  const int side = 2 * half_window + 1;
  const int margin = (patch.cols - side) / 2;
  const cv::Rect image_window(cvRound(at.x) - half_window, cvRound(at.y) - half_window, side, side);
  const bool window_inside = (image_window & cv::Rect(0, 0, image.cols, image.rows)) == image_window;
  double patch_mean = 0.0;
  double patch_sigma = 0.0;
  if (window_inside) WindowMeanAndSigma(patch, margin, margin, side, &patch_mean, &patch_sigma);
  // At the image's edge, or for a flat template, there is nothing to match: the template as is.
  if (!window_inside || !(patch_sigma > 1e-3)) {
    patch.copyTo(tile);
    return;
  }
  double image_mean = 0.0;
  double image_sigma = 0.0;
  WindowMeanAndSigma(image, image_window.x, image_window.y, side, &image_mean, &image_sigma);
  // The pixels cv::Mat::convertTo gives (it scales 8-bit images by a fused multiply-add in
  // float; the product of two floats is exact in double, so this rounds as it does).
  const double gain = image_sigma / patch_sigma;
  const float gain_f = static_cast<float>(gain);
  const float offset_f = static_cast<float>(image_mean - gain * patch_mean);
  for (int y = 0; y < patch.rows; ++y) {
    const uint8_t* in = patch.ptr<uint8_t>(y);
    uint8_t* out = tile.ptr<uint8_t>(y);
    for (int x = 0; x < patch.cols; ++x) {
      const double scaled = static_cast<double>(in[x]) * gain_f + offset_f;
      out[x] = cv::saturate_cast<uint8_t>(static_cast<float>(scaled));
    }
  }
}

}  // namespace

int StereoOdometry::Impl::AlignToTemplates(const std::vector<Match>& matches, Frame* frame) {
  const int num_levels = static_cast<int>(frame->left.pyramid.size());
  std::vector<std::vector<int>> matches_by_level(num_levels);
  for (size_t i = 0; i < matches.size(); ++i) {
    const Landmark& landmark = Lm(matches[i].landmark);
    if (landmark.template_patch.empty() || landmark.template_level >= num_levels) continue;
    matches_by_level[landmark.template_level].push_back(static_cast<int>(i));
  }
  const int side = TemplateSide(options.alignment_half_window_px);
  int aligned = 0;
  for (int level = 0; level < num_levels; ++level) {
    const std::vector<int>& members = matches_by_level[level];
    const cv::Mat& image = frame->left.pyramid[level];
    // The templates side by side in one image, so that one optical-flow call aligns them all
    // against the level image; the call wants both images the same size, so a level with
    // more templates than the mosaic holds takes several calls.
    const int tiles_per_mosaic = (image.cols / side) * (image.rows / side);
    if (tiles_per_mosaic == 0) continue;
    for (size_t first = 0; first < members.size(); first += tiles_per_mosaic) {
      const size_t last = std::min(members.size(), first + tiles_per_mosaic);
      std::vector<Match> batch;
      for (size_t k = first; k < last; ++k) batch.push_back(matches[members[k]]);
      aligned += AlignBatch(batch, level, frame);
    }
  }
  return aligned;
}

int StereoOdometry::Impl::AlignBatch(const std::vector<Match>& batch, int level, Frame* frame) {
  const cv::Mat& image = frame->left.pyramid[level];
  const int half = options.alignment_half_window_px;
  const int side = TemplateSide(half);
  const int tiles_per_row = image.cols / side;
  const int count = static_cast<int>(batch.size());
  cv::Mat mosaic(image.size(), CV_8UC1, cv::Scalar(0));
  std::vector<cv::Point2f> template_centres(count);
  std::vector<cv::Point2f> positions(count);
  for (int k = 0; k < count; ++k) {
    const Landmark& landmark = Lm(batch[k].landmark);
    const cv::Rect tile((k % tiles_per_row) * side, (k / tiles_per_row) * side, side, side);
    positions[k] = frame->left.ImageToLevel(level, frame->left.keypoints[batch[k].feature].pt);
    const cv::Mat patch(side, side, CV_8UC1, const_cast<uint8_t*>(landmark.template_patch.data()));
    if (options.alignment_normalize_gain) {
      MatchGainAndOffset(patch, image, positions[k], half, mosaic(tile));
    } else {
      patch.copyTo(mosaic(tile));
    }
    template_centres[k] = cv::Point2f(tile.x + side / 2, tile.y + side / 2);
  }
  const std::vector<cv::Point2f> corners = positions;
  std::vector<uchar> status;
  std::vector<float> error;
  // Steps under 0.001 px stop the optical flow; at most 30 iterations (it converges in a few
  // from a corner within a pixel). One level: the corner is the starting point.
  const cv::TermCriteria criteria(cv::TermCriteria::COUNT + cv::TermCriteria::EPS, 30, 1e-3);
  cv::calcOpticalFlowPyrLK(mosaic, image, template_centres, positions, status, error,
                           cv::Size(2 * half + 1, 2 * half + 1), 0, criteria,
                           cv::OPTFLOW_USE_INITIAL_FLOW);
  // An aligned position more than this many level pixels from the matched corner found
  // another texture detail, not the corner's sub-pixel position: keep the corner.
  constexpr float kMaxShiftPx = 1.5f;
  int aligned = 0;
  for (int k = 0; k < count; ++k) {
    const cv::Point2f shift = positions[k] - corners[k];
    if (!status[k] || !(std::abs(shift.x) <= kMaxShiftPx && std::abs(shift.y) <= kMaxShiftPx)) {
      continue;
    }
    const int feature = batch[k].feature;
    cv::KeyPoint& keypoint = frame->left.keypoints[feature];
    const cv::Point2d moved = frame->left.LevelToImage(level, positions[k]);
    if (frame->u_right[feature] >= 0.0f) {
      frame->u_right[feature] += static_cast<float>(moved.x - keypoint.pt.x);
    }
    keypoint.pt = cv::Point2f(static_cast<float>(moved.x), static_cast<float>(moved.y));
    ++aligned;
  }
  return aligned;
}

bool StereoOdometry::Impl::NeedKeyframe(const Rigid3d& cam_from_world, int num_tracked) const {
  if (last_keyframe < 0) return true;
  if (frames_since_keyframe >= options.keyframe_max_frames) return true;
  if (num_tracked < options.keyframe_min_tracked) return true;
  if (num_tracked < options.keyframe_tracked_ratio * reference_tracked) return true;
  const Rigid3d& keyframe_pose = map.frames[keyframes[last_keyframe].map_frame].cam_from_world;
  const Eigen::Vector3d center = cam_from_world.Inverse().translation;
  const Eigen::Vector3d keyframe_center = keyframe_pose.Inverse().translation;
  if ((center - keyframe_center).norm() > options.keyframe_max_distance_m) return true;
  const double angle_deg =
      RotationAngleBetween(cam_from_world.rotation, keyframe_pose.rotation) * 180.0 / M_PI;
  return angle_deg > options.keyframe_max_rotation_deg;
}

void StereoOdometry::Impl::CreateKeyframe(const Frame& frame, int map_frame,
                                          const std::vector<int>& feature_landmark) {
  const int keyframe_id = static_cast<int>(keyframes.size());
  keyframes.emplace_back();
  Keyframe& keyframe = keyframes.back();
  keyframe.map_frame = map_frame;
  keyframe.num_features = frame.left.size();
  keyframe.features.resize(frame.left.size());
  for (int feature = 0; feature < frame.left.size(); ++feature) {
    KeyframeFeature& record = keyframe.features[feature];
    record.x = frame.left.keypoints[feature].pt.x;
    record.y = frame.left.keypoints[feature].pt.y;
    record.octave = frame.left.keypoints[feature].octave;
    record.u_right = frame.u_right[feature];
    record.landmark = feature_landmark[feature];
  }
  keyframe.last_used = static_cast<int>(keyframes.size());
  resident_keyframe_ids.push_back(keyframe_id);
  map.frames[map_frame].is_keyframe = true;
  const Rigid3d world_from_cam = map.frames[map_frame].cam_from_world.Inverse();
  const double focal_baseline = rig.fx * rig.baseline_m;
  int tracked = 0;
  for (int feature = 0; feature < frame.left.size(); ++feature) {
    const cv::KeyPoint& keypoint = frame.left.keypoints[feature];
    int id = keyframe.features[feature].landmark;
    if (id >= 0) {
      ++tracked;
    } else {
      const float u_right = frame.u_right[feature];
      if (u_right < 0.0f) continue;
      const double disparity = keypoint.pt.x - u_right;
      if (disparity <= 0.0 || focal_baseline / disparity > options.max_new_landmark_depth_m) {
        continue;
      }
      id = NewLandmark();
      Landmark& created = Lm(id);
      created.point_in_world =
          world_from_cam * rig.Backproject(keypoint.pt.x, keypoint.pt.y, disparity);
      created.created_keyframe = keyframe_id;
      created.visible = 1;
      created.found = 1;
      if (options.align_tracked_features) CopyTemplate(frame.left, keypoint, &created);
      recent_landmarks.push_back(id);
      keyframe.features[feature].landmark = id;
    }
    Landmark& landmark = Lm(id);
    ++landmark.resident_refs;
    // The newest view's descriptor: appearance drifts slowly along a flight.
    std::memcpy(landmark.descriptor.data(), frame.left.descriptors.ptr<unsigned char>(feature), 32);
    landmark.octave = keypoint.octave;
    landmark.observations.push_back({keyframe_id, feature});
  }
  UpdateCovisibility(keyframe_id);
  last_keyframe = keyframe_id;
  frames_since_keyframe = 0;
  // The reference count is taken at the first frame tracked after this keyframe: the
  // keyframe's own fresh stereo points are not all trackable, so they would set it too high.
  reference_tracked = 0;
  (void)tracked;

  const FrameGroundNormal& ground = map.frames[map_frame].ground;
  if (!ground.measured) {
    // SetGround counts it, with the pose it has now, when its ground arrives.
    unmeasured_keyframe_rotations[map_frame] = world_from_cam.rotation;
  } else {
    CountKeyframeGround(ground, world_from_cam.rotation);
  }
  report->num_keyframes = static_cast<int>(keyframes.size());
}

void StereoOdometry::Impl::CountKeyframeGround(const FrameGroundNormal& ground,
                                               const Eigen::Quaterniond& world_from_cam_rotation) {
  if (ground.valid && !normal_initialized) {
    map.normal_in_world = (world_from_cam_rotation * ground.normal_in_cam).normalized();
    report->initial_normal_in_world = map.normal_in_world;
    normal_initialized = true;
  }
  if (ground.valid && normal_initialized) ++normal_keyframes;
}

void StereoOdometry::Impl::SetGround(int frame_index, const FrameGroundNormal& ground) {
  const auto frame = std::lower_bound(
      map.frames.begin(), map.frames.end(), frame_index,
      [](const MapFrame& f, int index) { return f.frame_index < index; });
  if (frame == map.frames.end() || frame->frame_index != frame_index) {
    throw std::invalid_argument("StereoOdometry::SetGround: frame " + std::to_string(frame_index) +
                                " was not tracked");
  }
  if (frame->ground.measured) {
    throw std::invalid_argument("StereoOdometry::SetGround: frame " + std::to_string(frame_index) +
                                " already has its ground");
  }
  if (!ground.measured) {
    throw std::invalid_argument("StereoOdometry::SetGround: the ground of frame " +
                                std::to_string(frame_index) + " is not a measurement");
  }
  frame->ground = ground;
  if (frame->ground.valid) frame->ground.normal_in_cam.normalize();
  const int map_frame = static_cast<int>(frame - map.frames.begin());
  const auto rotation = unmeasured_keyframe_rotations.find(map_frame);
  if (rotation == unmeasured_keyframe_rotations.end()) return;  // not a keyframe
  CountKeyframeGround(frame->ground, rotation->second);
  unmeasured_keyframe_rotations.erase(rotation);
  // Without the factor n_w is only initialised, never optimised: it is fixed once the window
  // has its keyframes, as the local BA would have decided.
  if (normal_initialized && normal_keyframes >= options.normal_window_keyframes) {
    normal_fixed = true;
  }
  report->normal_in_world = map.normal_in_world;
  report->normal_fixed = normal_fixed;
}

void StereoOdometry::Impl::UpdateCovisibility(int keyframe_id) {
  std::map<int, int> shared;
  for (const KeyframeFeature& feature : keyframes[keyframe_id].features) {
    if (feature.landmark < 0) continue;
    for (const KeyframeObservation& observation : Lm(feature.landmark).observations) {
      if (observation.keyframe != keyframe_id) ++shared[observation.keyframe];
    }
  }
  std::vector<std::pair<int, int>> ranked;  // (-count, keyframe) sorts most shared first
  for (const auto& [other, count] : shared) {
    if (count >= options.min_covisible_landmarks) ranked.emplace_back(-count, other);
  }
  std::sort(ranked.begin(), ranked.end());
  std::vector<int>& covisible = keyframes[keyframe_id].covisible;
  covisible.clear();
  for (const auto& [negative_count, other] : ranked) covisible.push_back(other);
}

void StereoOdometry::Impl::InvalidateLandmark(int id) {
  if (!LandmarkValid(id)) return;
  Landmark& landmark = Lm(id);
  landmark.valid = false;
  for (const KeyframeObservation& observation : landmark.observations) {
    Keyframe& keyframe = keyframes[observation.keyframe];
    if (keyframe.resident) {
      keyframe.features[observation.feature].landmark = -1;
      DropLandmarkRef(id);
    } else {
      // Patched in the spill file: paging the keyframe in would bring all its landmarks.
      const int32_t none = -1;
      spill.WriteAt(static_cast<uint64_t>(keyframe.spill_offset) +
                        observation.feature * sizeof(KeyframeFeature) +
                        offsetof(KeyframeFeature, landmark),
                    &none, sizeof(none));
    }
  }
  landmark.observations.clear();
  MarkReleaseCandidate(id);  // released at the next eviction pass, not while it is in use
  ++report->num_culled_landmarks;
}

void StereoOdometry::Impl::UpdateNormalWeight() {
  std::vector<Eigen::Vector2d> residuals;
  for (int k = static_cast<int>(keyframes.size()) - 1;
       k >= 0 && static_cast<int>(residuals.size()) < options.normal_noise_keyframes; --k) {
    const MapFrame& frame = map.frames[keyframes[k].map_frame];
    if (!frame.ground.valid) continue;
    residuals.push_back(NormalResidual(frame.cam_from_world.rotation.toRotationMatrix(),
                                       map.normal_in_world, frame.ground.normal_in_cam));
  }
  std::reverse(residuals.begin(), residuals.end());  // time order for the autocorrelation
  const NormalWeightEstimate estimate =
      EstimateNormalWeight(residuals, kMinNormalSigmaRad, kMaxNormalWeight);
  if (!estimate.valid) return;
  normal_weight = estimate.weight;
  pose_options.normal_weight = normal_weight;
  report->normal_weight = normal_weight;
  report->normal_sigma_deg = estimate.sigma_rad * 180.0 / M_PI;
  report->normal_tau = estimate.tau;
  ++report->num_normal_weight_updates;
}

void StereoOdometry::Impl::LocalBundleAdjustment(int newest) {
  // The window: the newest keyframe and its best covisible ones.
  std::vector<int> window = {newest};
  for (int other : keyframes[newest].covisible) {
    if (static_cast<int>(window.size()) >= options.local_window_keyframes) break;
    window.push_back(other);
  }
  if (window.size() < 2) return;
  std::vector<char> in_window(keyframes.size(), 0);
  for (int keyframe : window) in_window[keyframe] = 1;

  std::vector<int> local_landmarks;
  std::vector<char> taken(landmark_where.size(), 0);
  std::map<int, int> outside_count;  // keyframes outside the window seeing local landmarks
  for (int keyframe : window) {
    for (const KeyframeFeature& feature : TouchKeyframe(keyframe).features) {
      const int id = feature.landmark;
      if (id < 0 || taken[id] || !LandmarkValid(id)) continue;
      taken[id] = 1;
      local_landmarks.push_back(id);
      for (const KeyframeObservation& observation : Lm(id).observations) {
        if (!in_window[observation.keyframe]) ++outside_count[observation.keyframe];
      }
    }
  }
  std::vector<std::pair<int, int>> ranked;
  for (const auto& [keyframe, count] : outside_count) ranked.emplace_back(-count, keyframe);
  std::sort(ranked.begin(), ranked.end());
  std::vector<char> is_fixed(keyframes.size(), 0);
  std::vector<int> fixed;
  for (const auto& [negative_count, keyframe] : ranked) {
    if (static_cast<int>(fixed.size()) >= options.max_fixed_keyframes) break;
    fixed.push_back(keyframe);
    is_fixed[keyframe] = 1;
  }
  if (fixed.empty()) {
    // No outer keyframe holds the gauge: hold the oldest of the window.
    const int oldest = *std::min_element(window.begin(), window.end());
    fixed.push_back(oldest);
    is_fixed[oldest] = 1;
    in_window[oldest] = 0;
  }
  // Their features are read below (the window's are in memory already).
  for (int keyframe : fixed) TouchKeyframe(keyframe);

  const bool normal_free = options.normal_weight > 0.0 && normal_initialized && !normal_fixed;
  const double huber_stereo = std::sqrt(options.chi2_stereo);
  const double huber_mono = std::sqrt(options.chi2_mono);
  const double scale_factor = options.features.scale_factor;

  struct Residual {
    int landmark;
    int keyframe;
    int feature;
  };
  // One loss object per kind, shared by all residual blocks (the problem does not own them),
  // and no per-block safety checks (the blocks are distinct by construction): thousands of
  // allocations and set insertions fewer per local BA, the same problem and solution.
  ceres::HuberLoss stereo_loss(huber_stereo);
  ceres::HuberLoss mono_loss(huber_mono);
  ceres::ScaledLoss normal_loss(new ceres::HuberLoss(options.normal_huber), normal_weight,
                                ceres::TAKE_OWNERSHIP);
  ceres::Problem::Options problem_options;
  problem_options.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  problem_options.disable_all_safety_checks = true;
  auto build_and_solve = [&](bool robust, int iterations, std::vector<Residual>* used) {
    ceres::Problem problem(problem_options);
    used->clear();
    for (int id : local_landmarks) {
      Landmark& landmark = Lm(id);
      if (!landmark.valid) continue;
      double* point = landmark.point_in_world.data();
      for (const KeyframeObservation& observation : landmark.observations) {
        const int keyframe = observation.keyframe;
        if (!in_window[keyframe] && !is_fixed[keyframe]) continue;
        const Keyframe& data = keyframes[keyframe];
        Rigid3d* pose = &map.frames[data.map_frame].cam_from_world;
        AddPoseParameterBlocks(&problem, pose);
        const KeyframeFeature& keypoint = data.features[observation.feature];
        const float u_right = keypoint.u_right;
        const double sqrt_weight = PyramidLevelSqrtWeight(keypoint.octave, scale_factor);
        if (u_right >= 0.0f) {
          problem.AddResidualBlock(
              StereoReprojectionCost::Create(rig, Eigen::Vector3d(keypoint.x, keypoint.y, u_right),
                                             sqrt_weight, options.stereo_disparity_weight),
              robust ? &stereo_loss : nullptr, Rotation(pose), Translation(pose), point);
        } else {
          problem.AddResidualBlock(
              MonoReprojectionCost::Create(rig, Eigen::Vector2d(keypoint.x, keypoint.y),
                                           sqrt_weight),
              robust ? &mono_loss : nullptr, Rotation(pose),
              Translation(pose), point);
        }
        used->push_back({id, keyframe, observation.feature});
      }
    }
    if (used->empty()) return;
    if (options.normal_weight > 0.0 && normal_initialized) {
      AddUnitVectorParameterBlock(&problem, &map.normal_in_world);
      int normal_terms = 0;
      for (size_t keyframe = 0; keyframe < keyframes.size(); ++keyframe) {
        // Window keyframes always; fixed ones only while they still inform n_w.
        if (!in_window[keyframe] && !(is_fixed[keyframe] && normal_free)) continue;
        Rigid3d* pose = &map.frames[keyframes[keyframe].map_frame].cam_from_world;
        if (!problem.HasParameterBlock(Rotation(pose))) continue;
        const FrameGroundNormal& ground = map.frames[keyframes[keyframe].map_frame].ground;
        if (!ground.valid) continue;
        problem.AddResidualBlock(GroundNormalCost::Create(ground.normal_in_cam), &normal_loss,
                                 Rotation(pose), map.normal_in_world.data());
        ++normal_terms;
      }
      if (!normal_free || normal_terms == 0) {
        problem.SetParameterBlockConstant(map.normal_in_world.data());
      }
    }
    for (size_t keyframe = 0; keyframe < keyframes.size(); ++keyframe) {
      if (!is_fixed[keyframe]) continue;
      Rigid3d* pose = &map.frames[keyframes[keyframe].map_frame].cam_from_world;
      if (problem.HasParameterBlock(Rotation(pose))) SetPoseConstant(&problem, pose);
    }
    ceres::Solver::Options solver_options;
    solver_options.linear_solver_type = ceres::DENSE_SCHUR;
    solver_options.max_num_iterations = iterations;
    solver_options.num_threads = 1;
    solver_options.logging_type = ceres::SILENT;
    solver_options.function_tolerance = 1e-6;
    ceres::Solver::Summary summary;
    ceres::Solve(solver_options, &problem, &summary);
  };

  std::vector<Residual> used;
  build_and_solve(true, std::max(1, options.local_ba_iterations / 2), &used);
  // χ² test: drop the observations that do not fit, then solve again without them.
  int rejected = 0;
  for (const Residual& residual : used) {
    Landmark& landmark = Lm(residual.landmark);
    if (!landmark.valid) continue;
    Keyframe& data = keyframes[residual.keyframe];
    const Rigid3d& pose = map.frames[data.map_frame].cam_from_world;
    const Eigen::Vector3d point_in_cam = pose * landmark.point_in_world;
    const KeyframeFeature& keypoint = data.features[residual.feature];
    const float u_right = keypoint.u_right;
    bool outlier = point_in_cam.z() <= 0.05;
    if (!outlier) {
      const bool has_right = u_right >= 0.0f;
      const double chi2 = ReprojectionChiSquare(
          rig, Eigen::Vector3d(keypoint.x, keypoint.y, has_right ? u_right : 0.0f), has_right,
          point_in_cam, PyramidLevelSqrtWeight(keypoint.octave, scale_factor),
          options.stereo_disparity_weight);
      outlier = chi2 > (has_right ? options.chi2_stereo : options.chi2_mono);
    }
    if (!outlier) continue;
    ++rejected;
    data.features[residual.feature].landmark = -1;
    DropLandmarkRef(residual.landmark);
    std::vector<KeyframeObservation>& observations = landmark.observations;
    observations.erase(std::remove_if(observations.begin(), observations.end(),
                                      [&](const KeyframeObservation& o) {
                                        return o.keyframe == residual.keyframe &&
                                               o.feature == residual.feature;
                                      }),
                       observations.end());
    if (observations.empty()) InvalidateLandmark(residual.landmark);
  }
  report->num_rejected_observations += rejected;
  build_and_solve(false, options.local_ba_iterations, &used);
  ++report->num_local_ba;
  if (normal_initialized && !normal_fixed &&
      normal_keyframes >= options.normal_window_keyframes) {
    normal_fixed = true;
  }
  if (normal_fixed && options.normal_weight > 0.0 &&
      options.normal_weight_mode == NormalWeightMode::kAuto) {
    UpdateNormalWeight();
  }
  report->normal_in_world = map.normal_in_world;
  report->normal_fixed = normal_fixed;
}

void StereoOdometry::Impl::CullLandmarks() {
  const int newest = static_cast<int>(keyframes.size()) - 1;
  std::vector<int> kept;
  for (int id : recent_landmarks) {
    if (!LandmarkValid(id)) continue;
    const Landmark& landmark = Lm(id);
    const int age = newest - landmark.created_keyframe;
    if (landmark.visible > 0 &&
        landmark.found < options.cull_min_found_ratio * landmark.visible) {
      InvalidateLandmark(id);
    } else if (age >= 2 && landmark.observations.size() < 2) {
      InvalidateLandmark(id);
    } else if (age < 3) {
      kept.push_back(id);
    }
  }
  recent_landmarks = std::move(kept);
}

void StereoOdometry::Impl::HandleLoss(const Frame& frame, const VoFrameInput& input,
                                      TrackingLossReason reason, VoFrameStats* stats) {
  if (!lost) {
    lost = true;
    lost_frames = 0;
    current_gap = TrackingGap();
    current_gap.first_frame_index = input.frame_index;
    current_gap.first_timestamp_s = input.timestamp_s;
    current_gap.reason = reason;
    LOG(WARNING) << "VO: tracking lost at frame " << input.frame_index << " ("
                 << ToString(reason) << ")";
  }
  current_gap.last_frame_index = input.frame_index;
  current_gap.last_timestamp_s = input.timestamp_s;
  ++lost_frames;
  if (!has_map) return;
  // Bridge with the motion model so that a new map continues the old world frame.
  Rigid3d bridged = last_cam_from_world;
  const double dt = input.timestamp_s - last_timestamp_s;
  if (velocity_valid && velocity_dt_s > 0.0 && dt > 0.0) {
    bridged = ScaleMotion(velocity, dt / velocity_dt_s) * last_cam_from_world;
  }
  last_cam_from_world = bridged;
  last_timestamp_s = input.timestamp_s;
  if (lost_frames >= options.reinit_after_lost_frames &&
      frame.stereo_points >= options.min_init_stereo_points) {
    StepTimer timer;
    InitializeMap(frame, input, bridged);
    ++report->num_reinitializations;
    CloseGap(true);
    stats->tracked = true;
    stats->keyframe = true;
    stats->mapping_ms = timer.WallMs();
    stats->mapping_cpu_ms = timer.CpuMs();
    LOG(WARNING) << "VO: re-initialised from stereo at frame " << input.frame_index;
  }
}

void StereoOdometry::Impl::CloseGap(bool reinitialized) {
  current_gap.reinitialized = reinitialized;
  report->gaps.push_back(current_gap);
  lost = false;
  lost_frames = 0;
}

void StereoOdometry::Impl::RebuildMapCache() const {
  if (!map_dirty) return;
  std::vector<int> new_id;
  map_cache = MapHead(&new_id);
  ForEachObservation(new_id, [this](const StereoObservation& observation) {
    map_cache.observations.push_back(observation);
  });
  map_dirty = false;
}

size_t StereoOdometry::Impl::ExportIds(std::vector<int>* new_id) const {
  // Compact the landmarks: only valid ones, renumbered in creation order.
  new_id->assign(landmark_where.size(), -1);
  int num_valid = 0;
  for (size_t id = 0; id < landmark_where.size(); ++id) {
    if (LandmarkValid(static_cast<int>(id))) (*new_id)[id] = num_valid++;
  }
  return static_cast<size_t>(num_valid);
}

SparseMap StereoOdometry::Impl::MapHead(std::vector<int>* new_id) const {
  SparseMap head;
  head.rig = map.rig;
  head.frames = map.frames;
  head.normal_in_world = map.normal_in_world;
  head.landmarks.reserve(ExportIds(new_id));
  for (size_t id = 0; id < landmark_where.size(); ++id) {
    if ((*new_id)[id] < 0) continue;
    MapLandmark landmark;
    landmark.point_in_world = LandmarkPoint(static_cast<int>(id));
    head.landmarks.push_back(landmark);
  }
  return head;
}

void StereoOdometry::Impl::ForEachObservation(
    const std::vector<int>& new_id,
    const std::function<void(const StereoObservation&)>& visit) const {
  std::vector<int> keyframe_of_frame(map.frames.size(), -1);
  for (size_t k = 0; k < keyframes.size(); ++k) keyframe_of_frame[keyframes[k].map_frame] = k;
  std::vector<KeyframeFeature> scratch;
  for (size_t frame = 0; frame < map.frames.size(); ++frame) {
    const int keyframe = keyframe_of_frame[frame];
    if (keyframe >= 0) {
      const std::vector<KeyframeFeature>& features = KeyframeFeatures(keyframe, &scratch);
      for (const KeyframeFeature& feature : features) {
        const int id = feature.landmark;
        if (id < 0 || new_id[id] < 0) continue;
        StereoObservation observation;
        observation.frame_id = static_cast<int>(frame);
        observation.landmark_id = new_id[id];
        observation.octave = feature.octave;
        observation.has_right = feature.u_right >= 0.0f;
        observation.measurement = Eigen::Vector3d(feature.x, feature.y,
                                                  observation.has_right ? feature.u_right : -1.0);
        visit(observation);
      }
    } else {
      frame_observations.ForEach(frame, [&](const FrameObservation& recorded) {
        if (new_id[recorded.landmark] < 0) return;
        StereoObservation observation;
        observation.frame_id = static_cast<int>(frame);
        observation.landmark_id = new_id[recorded.landmark];
        observation.octave = recorded.octave;
        observation.has_right = recorded.has_right;
        observation.measurement = recorded.Measurement();
        if (!recorded.has_right) observation.measurement.z() = -1.0;
        visit(observation);
      });
    }
  }
}

// --- Memory: resident and spilled keyframes and landmarks.

Landmark& StereoOdometry::Impl::Lm(int id) {
  const int64_t where = landmark_where[id];
  if (where >= 0) return landmark_pool[static_cast<int>(where)];
  if (where == kLandmarkReleased) {
    throw std::logic_error("StereoOdometry: landmark " + std::to_string(id) +
                           " was culled and released, yet read");
  }
  // Read back: a keyframe that names it is being paged in, or (never on the paths above) a
  // landmark reached without a resident keyframe, which the next eviction pass spills again.
  SpilledLandmarkHeader header;
  const uint64_t offset = SpillOffset(where);
  spill.Read(offset, &header, sizeof(header));
  const int slot = landmark_pool.Allocate();
  Landmark& landmark = landmark_pool[slot];
  landmark.point_in_world = Eigen::Vector3d(header.point_in_world[0], header.point_in_world[1],
                                            header.point_in_world[2]);
  landmark.valid = true;
  std::memcpy(landmark.descriptor.data(), header.descriptor, sizeof(header.descriptor));
  landmark.octave = header.octave;
  landmark.created_keyframe = header.created_keyframe;
  landmark.visible = header.visible;
  landmark.found = header.found;
  landmark.local_map_stamp = header.local_map_stamp;
  landmark.observations.resize(header.num_observations);
  const uint64_t observations_bytes = header.num_observations * sizeof(KeyframeObservation);
  if (header.num_observations > 0) {
    spill.Read(offset + sizeof(header), landmark.observations.data(), observations_bytes);
  }
  landmark.template_level = header.template_level;
  if (header.template_level >= 0) {
    const int side = TemplateSide(options.alignment_half_window_px);
    landmark.template_patch.resize(static_cast<size_t>(side) * side);
    spill.Read(offset + sizeof(header) + observations_bytes, landmark.template_patch.data(),
               landmark.template_patch.size());
  }
  landmark_where[id] = slot;
  ++report->spill.landmarks_reloaded;
  MarkReleaseCandidate(id);  // spilled again unless a resident keyframe names it by then
  return landmark;
}

const Landmark& StereoOdometry::Impl::ResidentLm(int id) const {
  const int64_t where = landmark_where[id];
  if (where < 0) {
    throw std::logic_error("StereoOdometry: landmark " + std::to_string(id) +
                           " of the local map is not in memory");
  }
  return landmark_pool[static_cast<int>(where)];
}

bool StereoOdometry::Impl::LandmarkValid(int id) const {
  const int64_t where = landmark_where[id];
  if (where >= 0) return landmark_pool[static_cast<int>(where)].valid;
  return where != kLandmarkReleased;  // spilled landmarks are valid
}

int StereoOdometry::Impl::NewLandmark() {
  const int id = static_cast<int>(landmark_where.size());
  landmark_where.push_back(landmark_pool.Allocate());
  return id;
}

void StereoOdometry::Impl::MarkReleaseCandidate(int id) {
  Landmark& landmark = landmark_pool[static_cast<int>(landmark_where[id])];
  if (landmark.release_candidate) return;
  landmark.release_candidate = true;
  release_candidates.push_back(id);
}

void StereoOdometry::Impl::DropLandmarkRef(int id) {
  Landmark& landmark = landmark_pool[static_cast<int>(landmark_where[id])];
  if (--landmark.resident_refs == 0) MarkReleaseCandidate(id);
}

Keyframe& StereoOdometry::Impl::TouchKeyframe(int k) {
  Keyframe& keyframe = keyframes[k];
  keyframe.last_used = static_cast<int>(keyframes.size());
  if (keyframe.resident) return keyframe;
  keyframe.features.resize(keyframe.num_features);
  spill.Read(static_cast<uint64_t>(keyframe.spill_offset), keyframe.features.data(),
             keyframe.features.size() * sizeof(KeyframeFeature));
  keyframe.resident = true;
  resident_keyframe_ids.push_back(k);
  ++report->spill.keyframes_reloaded;
  // A resident keyframe's landmarks are resident (tracking reads them through it).
  for (const KeyframeFeature& feature : keyframe.features) {
    if (feature.landmark >= 0) ++Lm(feature.landmark).resident_refs;
  }
  return keyframe;
}

void StereoOdometry::Impl::SpillKeyframe(int k) {
  Keyframe& keyframe = keyframes[k];
  const size_t bytes = keyframe.features.size() * sizeof(KeyframeFeature);
  if (keyframe.spill_offset >= 0) {
    spill.WriteAt(static_cast<uint64_t>(keyframe.spill_offset), keyframe.features.data(), bytes);
  } else {
    keyframe.spill_offset = static_cast<int64_t>(spill.Append(keyframe.features.data(), bytes));
  }
  for (const KeyframeFeature& feature : keyframe.features) {
    if (feature.landmark >= 0) DropLandmarkRef(feature.landmark);
  }
  std::vector<KeyframeFeature>().swap(keyframe.features);
  std::vector<int>().swap(keyframe.covisible);  // never read again (only the newest's is)
  keyframe.resident = false;
  ++report->spill.keyframes_spilled;
}

void StereoOdometry::Impl::SpillLandmark(int id) {
  const int slot = static_cast<int>(landmark_where[id]);
  const Landmark& landmark = landmark_pool[slot];
  SpilledLandmarkHeader header;
  std::memset(&header, 0, sizeof(header));
  for (int i = 0; i < 3; ++i) header.point_in_world[i] = landmark.point_in_world[i];
  std::memcpy(header.descriptor, landmark.descriptor.data(), sizeof(header.descriptor));
  header.octave = landmark.octave;
  header.created_keyframe = landmark.created_keyframe;
  header.visible = landmark.visible;
  header.found = landmark.found;
  header.local_map_stamp = landmark.local_map_stamp;
  header.num_observations = static_cast<int32_t>(landmark.observations.size());
  header.template_level = landmark.template_patch.empty() ? -1 : landmark.template_level;
  // A new record each time (its observation list may have grown since the last one).
  const uint64_t offset = spill.Append(&header, sizeof(header));
  if (!landmark.observations.empty()) {
    spill.Append(landmark.observations.data(),
                 landmark.observations.size() * sizeof(KeyframeObservation));
  }
  if (!landmark.template_patch.empty()) {
    spill.Append(landmark.template_patch.data(), landmark.template_patch.size());
  }
  landmark_where[id] = SpilledAt(offset);
  landmark_pool.Release(slot);
  ++report->spill.landmarks_spilled;
}

void StereoOdometry::Impl::EvictUntouched() {
  if (spill_options.resident_keyframes > 0) {
    const int now = static_cast<int>(keyframes.size());
    std::vector<int> kept;
    for (int k : resident_keyframe_ids) {
      if (k != last_keyframe && keyframes[k].last_used + spill_options.resident_keyframes <= now) {
        SpillKeyframe(k);
      } else {
        kept.push_back(k);
      }
    }
    resident_keyframe_ids = std::move(kept);
  }
  // Landmarks: culled ones are released; valid ones that no resident keyframe names are
  // spilled, unless the next frame's local map takes them from the last frame's matches, or
  // the culling still judges them (recent landmarks): those wait for a later pass.
  ++eviction_pass;
  for (int id : last_frame_landmarks) {
    if (landmark_where[id] >= 0) landmark_pool[static_cast<int>(landmark_where[id])].pin_stamp = eviction_pass;
  }
  for (int id : recent_landmarks) {
    if (landmark_where[id] >= 0) landmark_pool[static_cast<int>(landmark_where[id])].pin_stamp = eviction_pass;
  }
  std::vector<int> waiting;
  for (int id : release_candidates) {
    if (landmark_where[id] < 0) continue;  // spilled or released already
    const int slot = static_cast<int>(landmark_where[id]);
    Landmark& landmark = landmark_pool[slot];
    if (!landmark.valid) {
      // Nothing reads a culled landmark but its validity (the lists above check it first).
      landmark_where[id] = kLandmarkReleased;
      landmark_pool.Release(slot);
      continue;
    }
    if (landmark.resident_refs > 0 || spill_options.resident_keyframes == 0) {
      landmark.release_candidate = false;  // listed again when its last reference goes
      continue;
    }
    if (landmark.pin_stamp == eviction_pass) {
      waiting.push_back(id);
      continue;
    }
    SpillLandmark(id);
  }
  release_candidates = std::move(waiting);
  UpdateSpillStats();
}

void StereoOdometry::Impl::UpdateSpillStats() {
  VoSpillStats& stats = report->spill;
  stats.resident_keyframes = static_cast<int>(resident_keyframe_ids.size());
  stats.resident_landmarks = landmark_pool.in_use();
  stats.max_resident_keyframes = std::max(stats.max_resident_keyframes, stats.resident_keyframes);
  stats.max_resident_landmarks = std::max(stats.max_resident_landmarks, stats.resident_landmarks);
  stats.file_bytes = spill.size();
  stats.memory_only = spill.memory_only();
}

const std::vector<KeyframeFeature>& StereoOdometry::Impl::KeyframeFeatures(
    int k, std::vector<KeyframeFeature>* scratch) const {
  const Keyframe& keyframe = keyframes[k];
  if (keyframe.resident) return keyframe.features;
  scratch->resize(keyframe.num_features);
  spill.Read(static_cast<uint64_t>(keyframe.spill_offset), scratch->data(),
             scratch->size() * sizeof(KeyframeFeature));
  return *scratch;
}

Eigen::Vector3d StereoOdometry::Impl::LandmarkPoint(int id) const {
  const int64_t where = landmark_where[id];
  if (where >= 0) return landmark_pool[static_cast<int>(where)].point_in_world;
  SpilledLandmarkHeader header;
  spill.Read(SpillOffset(where), &header, sizeof(header));
  return Eigen::Vector3d(header.point_in_world[0], header.point_in_world[1],
                         header.point_in_world[2]);
}

nlohmann::ordered_json VoReportToJson(const VoReport& report, bool with_frames) {
  nlohmann::ordered_json j;
  int tracked = 0;
  int keyframes = 0;
  int pnp = 0;
  std::vector<double> features_ms;
  std::vector<double> tracking_ms;
  std::vector<double> frontend_ms;
  std::vector<double> mapping_ms;
  std::vector<double> frontend_cpu_ms;
  std::vector<double> features_cpu_ms;
  std::vector<double> tracking_cpu_ms;
  std::vector<double> mapping_cpu_ms;
  for (const VoFrameStats& frame : report.frames) {
    features_cpu_ms.push_back(frame.features_cpu_ms);
    tracking_cpu_ms.push_back(frame.tracking_cpu_ms);
    frontend_cpu_ms.push_back(frame.features_cpu_ms + frame.tracking_cpu_ms);
    if (frame.keyframe) mapping_cpu_ms.push_back(frame.mapping_cpu_ms);
    tracked += frame.tracked;
    keyframes += frame.keyframe;
    pnp += frame.used_pnp;
    features_ms.push_back(frame.features_ms);
    tracking_ms.push_back(frame.tracking_ms);
    frontend_ms.push_back(frame.features_ms + frame.tracking_ms);
    if (frame.keyframe) mapping_ms.push_back(frame.mapping_ms);
  }
  j["num_frames"] = report.frames.size();
  j["num_tracked"] = tracked;
  j["num_keyframes"] = report.num_keyframes;
  j["num_pnp"] = pnp;
  j["num_reinitializations"] = report.num_reinitializations;
  j["num_local_ba"] = report.num_local_ba;
  j["num_culled_landmarks"] = report.num_culled_landmarks;
  j["num_rejected_observations"] = report.num_rejected_observations;
  j["initial_normal_in_world"] = {report.initial_normal_in_world.x(),
                                  report.initial_normal_in_world.y(),
                                  report.initial_normal_in_world.z()};
  j["normal_in_world"] = {report.normal_in_world.x(), report.normal_in_world.y(),
                          report.normal_in_world.z()};
  j["normal_fixed"] = report.normal_fixed;
  j["normal_weight"] = report.normal_weight;
  j["normal_sigma_deg"] = report.normal_sigma_deg;
  j["normal_tau_keyframes"] = report.normal_tau;
  j["normal_weight_updates"] = report.num_normal_weight_updates;
  auto stat = [](const std::vector<double>& values) {
    nlohmann::ordered_json s;
    s["median"] = Percentile(values, 0.5);
    s["p95"] = Percentile(values, 0.95);
    s["max"] = values.empty() ? 0.0 : *std::max_element(values.begin(), values.end());
    return s;
  };
  nlohmann::ordered_json timing;
  timing["features_ms"] = stat(features_ms);
  timing["tracking_ms"] = stat(tracking_ms);
  timing["features_plus_tracking_ms"] = stat(frontend_ms);
  timing["keyframe_mapping_ms"] = stat(mapping_ms);
  timing["features_cpu_ms"] = stat(features_cpu_ms);
  timing["tracking_cpu_ms"] = stat(tracking_cpu_ms);
  timing["features_plus_tracking_cpu_ms"] = stat(frontend_cpu_ms);
  timing["keyframe_mapping_cpu_ms"] = stat(mapping_cpu_ms);
  j["timing"] = timing;
  nlohmann::ordered_json gaps = nlohmann::ordered_json::array();
  for (const TrackingGap& gap : report.gaps) {
    nlohmann::ordered_json g;
    g["first_frame"] = gap.first_frame_index;
    g["last_frame"] = gap.last_frame_index;
    g["first_timestamp_s"] = gap.first_timestamp_s;
    g["last_timestamp_s"] = gap.last_timestamp_s;
    g["reason"] = ToString(gap.reason);
    g["resumed_by"] = gap.reinitialized ? "reinitialization" : "tracking";
    gaps.push_back(g);
  }
  j["gaps"] = gaps;
  nlohmann::ordered_json spill;
  spill["keyframes_spilled"] = report.spill.keyframes_spilled;
  spill["keyframes_reloaded"] = report.spill.keyframes_reloaded;
  spill["landmarks_spilled"] = report.spill.landmarks_spilled;
  spill["landmarks_reloaded"] = report.spill.landmarks_reloaded;
  spill["resident_keyframes"] = report.spill.resident_keyframes;
  spill["resident_landmarks"] = report.spill.resident_landmarks;
  spill["max_resident_keyframes"] = report.spill.max_resident_keyframes;
  spill["max_resident_landmarks"] = report.spill.max_resident_landmarks;
  spill["file_bytes"] = report.spill.file_bytes;
  spill["memory_only"] = report.spill.memory_only;
  j["spill"] = spill;
  if (with_frames) {
    nlohmann::ordered_json frames = nlohmann::ordered_json::array();
    for (const VoFrameStats& frame : report.frames) frames.push_back(VoFrameStatsToJson(frame));
    j["frames"] = frames;
  } else {
    j["frames"] = kVoReportFramesPlaceholder;
  }
  return j;
}

nlohmann::ordered_json VoFrameStatsToJson(const VoFrameStats& frame) {
  nlohmann::ordered_json f;
  f["frame"] = frame.frame_index;
  f["t"] = frame.timestamp_s;
  f["tracked"] = frame.tracked;
  f["keyframe"] = frame.keyframe;
  f["pnp"] = frame.used_pnp;
  f["normal"] = frame.used_normal;
  f["features"] = frame.features;
  f["stereo"] = frame.stereo_points;
  f["matches"] = frame.matches;
  f["inliers"] = frame.inliers;
  f["aligned"] = frame.aligned;
  f["features_ms"] = frame.features_ms;
  f["tracking_ms"] = frame.tracking_ms;
  f["mapping_ms"] = frame.mapping_ms;
  f["features_cpu_ms"] = frame.features_cpu_ms;
  f["tracking_cpu_ms"] = frame.tracking_cpu_ms;
  f["mapping_cpu_ms"] = frame.mapping_cpu_ms;
  return f;
}

void WriteJsonWithVoFrames(std::ostream& out, const nlohmann::ordered_json& document,
                           const VoReport& report, int depth) {
  const std::string text = document.dump(2);
  const std::string placeholder = nlohmann::ordered_json(kVoReportFramesPlaceholder).dump();
  const size_t at = text.find(placeholder);
  if (at == std::string::npos) {
    throw std::invalid_argument("WriteJsonWithVoFrames: the document has no frames placeholder");
  }
  out.write(text.data(), static_cast<std::streamsize>(at));
  // As dump(2) prints an array `depth` objects deep: its elements one level further in.
  const std::string indent(2 * depth, ' ');
  const std::string element_indent = indent + "  ";
  if (report.frames.empty()) {
    out << "[]";
  } else {
    out << "[\n";
    for (size_t i = 0; i < report.frames.size(); ++i) {
      if (i > 0) out << ",\n";
      const std::string element = VoFrameStatsToJson(report.frames[i]).dump(2);
      std::string indented = element_indent;
      indented.reserve(element.size() + 20 * element_indent.size());
      for (char c : element) {
        indented += c;
        if (c == '\n') indented += element_indent;
      }
      out << indented;
    }
    out << "\n" << indent << "]";
  }
  out.write(text.data() + at + placeholder.size(),
            static_cast<std::streamsize>(text.size() - at - placeholder.size()));
  out << "\n";
}

}  // namespace pavemap
