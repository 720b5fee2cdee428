#include "pipelines/fuse_stage.h"

#include <glog/logging.h>

#include <algorithm>
#include <cmath>
#include <condition_variable>
#include <deque>
#include <exception>
#include <filesystem>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <opencv2/core/utility.hpp>
#include <pthread.h>
#include <thread>
#include <vector>

#include "ba/run_ba.h"
#include "ba/sparse_map_io.h"
#include "core/error.h"
#include "core/progress.h"
#include "core/timer.h"
#include "geo/enu.h"
#include "io/atomic_write.h"
#include "io/flight_reader.h"
#include "io/json_file.h"
#include "io/trajectory_io.h"
#include "mapping/damage.h"
#include "mapping/depth_fusion.h"
#include "mapping/ply_map.h"
#include "pipelines/rig_stereo.h"
#include "stereo/motion_stereo.h"
#include "stereo/stereo_matcher.h"

namespace pavemap {
namespace fs = std::filesystem;
namespace {

struct Keyframe {
  int frame_index = 0;
  Rigid3d world_from_cam;
};

// enu_from_world as the eval stage writes it: a similarity p_enu = s R p_world + t.
struct Similarity {
  double scale = 1.0;
  Eigen::Quaterniond rotation = Eigen::Quaterniond::Identity();
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();
};

std::vector<double> RequireNumbers(const nlohmann::json& j, const char* key, size_t count,
                                   const std::string& path) {
  if (!j.contains(key) || !j[key].is_array() || j[key].size() != count) {
    ThrowInputError(path, std::string("field '") + key + "': expected an array of " +
                              std::to_string(count) + " numbers");
  }
  std::vector<double> values;
  for (const auto& v : j[key]) {
    if (!v.is_number()) {
      ThrowInputError(path, std::string("field '") + key + "': expected numbers");
    }
    values.push_back(v.get<double>());
  }
  return values;
}

Similarity ReadEnuFromWorld(const std::string& path, GeodeticPoint* origin) {
  const nlohmann::json j = ReadJsonFile(path);
  Similarity s;
  if (!j.contains("scale") || !j["scale"].is_number() || !(j["scale"].get<double>() > 0.0)) {
    ThrowInputError(path, "field 'scale': expected a positive number");
  }
  s.scale = j["scale"].get<double>();
  const std::vector<double> q = RequireNumbers(j, "rotation_xyzw", 4, path);
  s.rotation = Eigen::Quaterniond(q[3], q[0], q[1], q[2]);
  if (!(s.rotation.norm() > 1e-9)) ThrowInputError(path, "field 'rotation_xyzw': zero quaternion");
  s.rotation.normalize();
  const std::vector<double> t = RequireNumbers(j, "translation", 3, path);
  s.translation = Eigen::Vector3d(t[0], t[1], t[2]);
  const std::vector<double> o = RequireNumbers(j, "origin_lat_lon_alt", 3, path);
  *origin = GeodeticPoint{o[0], o[1], o[2]};
  return s;
}

GeodeticPoint ReadOriginJson(const std::string& path) {
  const nlohmann::json j = ReadJsonFile(path);
  GeodeticPoint origin;
  for (const char* key : {"latitude_deg", "longitude_deg", "altitude_m"}) {
    if (!j.contains(key) || !j[key].is_number()) {
      ThrowInputError(path, std::string("field '") + key + "': expected a number");
    }
  }
  origin.latitude_deg = j["latitude_deg"].get<double>();
  origin.longitude_deg = j["longitude_deg"].get<double>();
  origin.altitude_m = j["altitude_m"].get<double>();
  return origin;
}

// Keyframes from a TUM file: each flight frame gets the pose with its timestamp (1 ms), and
// a keyframe is taken whenever the camera has moved spacing_m since the last one.
std::vector<Keyframe> KeyframesFromPoses(const std::string& path, const FlightReader& reader,
                                         double spacing_m) {
  const std::vector<StampedPose> poses = ReadTumTrajectory(path);
  std::vector<Keyframe> keyframes;
  size_t next = 0;
  for (const FrameRecord& record : reader.frames()) {
    while (next < poses.size() && poses[next].timestamp_s < record.timestamp_s - 1e-3) ++next;
    if (next >= poses.size()) break;
    if (std::abs(poses[next].timestamp_s - record.timestamp_s) > 1e-3) continue;
    const Rigid3d& pose = poses[next].pose;
    if (keyframes.empty() ||
        (pose.translation - keyframes.back().world_from_cam.translation).norm() >= spacing_m) {
      keyframes.push_back({record.index, pose});
    }
  }
  if (keyframes.empty()) {
    ThrowInputError(path, "no pose matches a frame timestamp of " + reader.flight_dir() +
                              " (within 1 ms)");
  }
  return keyframes;
}


// One keyframe made ready for the fusion: loaded, matched, depth in the map's scale.
struct PreparedKeyframe {
  size_t keyframe = 0;
  bool loaded = false;  // false: the frame could not be read (the reader warned)
  bool ok = false;      // false: stereo failed (failure says why)
  std::string failure;
  bool rig_prefetched = false;  // the rig stereo came from FuseOptions::prefetched_rig_stereo
  double stereo_ms = 0.0;
  // Motion stereo (motion_stereo section): the partner keyframe (-1: none), its baseline, the
  // pixel counts of the depth combination and its share of stereo_ms.
  int partner = -1;
  double baseline_m = 0.0;
  std::string motion_failure;
  DepthCombineStats combine;
  double motion_ms = 0.0;
  FusionFrame frame;
};

// Prepares keyframes 0..n-1 and hands them out in order. With `workers` > 0 that many
// threads prepare keyframes side by side (each claims the next unclaimed keyframe), at most
// 2·workers+2 keyframes ahead of the consumer (bounded memory: a prepared keyframe is ~10 MB
// of images); with 0 everything runs inline in Next. A keyframe's result depends only on its
// index, so the sequence Next returns is the same either way. An exception of `prepare`
// is rethrown by Next at that keyframe (after the keyframes before it), as inline.
class KeyframePipeline {
 public:
  using Prepare = std::function<void(size_t, PreparedKeyframe*)>;
  KeyframePipeline(size_t count, Prepare prepare, int workers)
      : count_(count), prepare_(std::move(prepare)) {
    const int n = static_cast<int>(std::min<size_t>(static_cast<size_t>(std::max(0, workers)),
                                                    count_ > 1 ? count_ : 0));
    // Two keyframes per worker and two more, as the VO's prefetcher: with one more than the
    // workers, a slow keyframe (motion stereo takes 50-200 ms) left the other worker waiting
    // for the consumer (map stage of the 60 s flight 17.0 -> 16.5 s with 8).
    ahead_ = 2 * static_cast<size_t>(n) + 2;
    for (int i = 0; i < n; ++i) workers_.emplace_back([this] { Work(); });
  }
  ~KeyframePipeline() {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      stop_ = true;
    }
    changed_.notify_all();
    for (std::thread& worker : workers_) worker.join();
  }
  KeyframePipeline(const KeyframePipeline&) = delete;
  KeyframePipeline& operator=(const KeyframePipeline&) = delete;

  // The next keyframe in order; false after the last one.
  bool Next(PreparedKeyframe* out) {
    if (next_ >= count_) return false;
    if (workers_.empty()) {
      *out = PreparedKeyframe();
      prepare_(next_++, out);
      return true;
    }
    std::unique_lock<std::mutex> lock(mutex_);
    changed_.wait(lock, [this] { return ready_.count(next_) > 0; });
    Result result = std::move(ready_.at(next_));
    ready_.erase(next_);
    ++next_;
    changed_.notify_all();
    if (result.error) std::rethrow_exception(result.error);
    *out = std::move(result.prepared);
    return true;
  }

 private:
  struct Result {
    PreparedKeyframe prepared;
    std::exception_ptr error;
  };

  void Work() {
    pthread_setname_np(pthread_self(), "map-stereo");  // for profilers and top -H
    for (;;) {
      size_t k = 0;
      {
        std::unique_lock<std::mutex> lock(mutex_);
        changed_.wait(lock, [this] {
          return stop_ || failed_ || claimed_ >= count_ || claimed_ < next_ + ahead_;
        });
        // After a failure no later keyframe is started: Next stops at the failed one.
        if (stop_ || failed_ || claimed_ >= count_) return;
        k = claimed_++;
      }
      Result result;
      try {
        prepare_(k, &result.prepared);
      } catch (...) {
        result.error = std::current_exception();
      }
      std::lock_guard<std::mutex> lock(mutex_);
      if (result.error) failed_ = true;
      ready_.emplace(k, std::move(result));
      changed_.notify_all();
    }
  }

  const size_t count_;
  Prepare prepare_;
  size_t ahead_ = 1;
  size_t next_ = 0;     // the consumer's next keyframe
  size_t claimed_ = 0;  // keyframes below this are being or have been prepared
  bool failed_ = false;
  bool stop_ = false;
  std::mutex mutex_;
  std::condition_variable changed_;
  std::map<size_t, Result> ready_;
  std::vector<std::thread> workers_;
};

// The keyframes' images, loaded once and shared by the threads that need them: a keyframe's
// own stereo, and the motion stereo of keyframes that take it as their partner. Frames are
// read one at a time (FlightReader is not thread-safe); a frame being read by one thread is
// waited for by the others.
class KeyframeImages {
 public:
  using Load = std::function<bool(size_t, StereoFrame*)>;
  explicit KeyframeImages(Load load) : load_(std::move(load)) {}

  // Keyframe k's images; null when they could not be read (the reader warned).
  std::shared_ptr<const StereoFrame> Get(size_t k) {
    std::unique_lock<std::mutex> lock(mutex_);
    for (;;) {
      const auto it = entries_.find(k);
      if (it == entries_.end()) break;
      if (!it->second.loading) return it->second.frame;
      loaded_.wait(lock);
    }
    entries_[k].loading = true;
    lock.unlock();
    auto frame = std::make_shared<StereoFrame>();
    bool ok = false;
    try {
      std::lock_guard<std::mutex> read_lock(read_mutex_);
      ok = load_(k, frame.get());
    } catch (...) {
      lock.lock();
      entries_.erase(k);
      loaded_.notify_all();
      throw;
    }
    lock.lock();
    Entry& entry = entries_[k];
    entry.loading = false;
    if (ok) entry.frame = std::move(frame);
    loaded_.notify_all();
    return entry.frame;
  }

  // Forgets the frames below `first` (those being read stay until they are done).
  void ReleaseBelow(size_t first) {
    std::lock_guard<std::mutex> lock(mutex_);
    for (auto it = entries_.begin(); it != entries_.end() && it->first < first;) {
      it = it->second.loading ? std::next(it) : entries_.erase(it);
    }
  }

 private:
  struct Entry {
    bool loading = false;
    std::shared_ptr<const StereoFrame> frame;  // null: unreadable (or still loading)
  };
  Load load_;
  std::mutex mutex_;
  std::mutex read_mutex_;
  std::condition_variable loaded_;
  std::map<size_t, Entry> entries_;
};

}  // namespace

const char* ToString(PosesFrame frame) {
  switch (frame) {
    case PosesFrame::kWorld:
      return "world";
    case PosesFrame::kEnu:
      return "enu";
  }
  return "world";
}

PosesFrame ParsePosesFrame(const std::string& name, const std::string& context) {
  if (name == "world") return PosesFrame::kWorld;
  if (name == "enu") return PosesFrame::kEnu;
  throw InputError(context + ": unknown poses frame '" + name + "' (expected world or enu)");
}

void FuseOptions::Check() const {
  if (output_dir.empty()) throw InputError("fuse: the output directory is required");
  if (!(keyframe_spacing_m > 0.0)) {
    throw InputError("fuse: --keyframe-spacing must be positive, got " +
                     std::to_string(keyframe_spacing_m));
  }
  config.Check();
}

nlohmann::ordered_json FuseSummaryToJson(const FuseSummary& summary) {
  nlohmann::ordered_json j;
  j["num_keyframes"] = summary.num_keyframes;
  j["num_points"] = summary.num_points;
  j["num_damage_candidates"] = summary.num_damage_candidates;
  j["georeferenced"] = summary.georeferenced;
  j["stereo_ms_per_keyframe"] = summary.stereo_ms_per_keyframe;
  j["rig_prefetched_keyframes"] = summary.rig_prefetched_keyframes;
  j["fusion_ms_per_keyframe"] = summary.fusion_ms_per_keyframe;
  j["wall_s"] = summary.wall_s;
  j["peak_rss_mib"] = summary.peak_rss_mib;
  return j;
}

FuseSummary RunFuse(const FuseOptions& options) {
  options.Check();
  const Timer wall;
  const std::string& out = options.output_dir;

  std::string flight_dir = options.flight_dir;
  if (flight_dir.empty()) {
    const std::string report = out + "/report.json";
    if (!fs::exists(report)) {
      throw InputError("fuse: no --flight given and " + report + " does not exist");
    }
    const nlohmann::json j = ReadJsonFile(report);
    if (!j.contains("flight_dir") || !j["flight_dir"].is_string()) {
      ThrowInputError(report, "field 'flight_dir': expected a string");
    }
    flight_dir = j["flight_dir"].get<std::string>();
  }
  FlightReaderOptions input = options.config.input;
  input.keep_color = true;
  FlightReader reader(flight_dir, input);
  const StereoRig& rig = reader.rig();

  // Keyframes, their poses and the road's up direction, in the odometry (or ENU) frame.
  std::vector<Keyframe> keyframes;
  Eigen::Vector3d up_in_world = Eigen::Vector3d::UnitZ();
  std::string pose_source;
  if (!options.poses_path.empty()) {
    pose_source = options.poses_path;
    keyframes = KeyframesFromPoses(options.poses_path, reader, options.keyframe_spacing_m);
    if (options.poses_frame == PosesFrame::kWorld) {
      // A down-looking camera: up is against the first keyframe's optical axis.
      up_in_world = keyframes.front().world_from_cam.rotation * Eigen::Vector3d(0, 0, -1);
    }
  } else {
    std::string path = options.sparse_map_path;
    if (path.empty()) {
      path = out + "/ba/" + kOptimisedSparseMapFileName;
      if (!fs::exists(path)) path = out + "/vo/" + kSparseMapFileName;
    }
    pose_source = path;
    // Poses only: the observations (most of the file) are never used here.
    const SparseMap map = ReadSparseMap(path, SparseMapParts::kFramesOnly);
    for (const MapFrame& frame : map.frames) {
      if (frame.is_keyframe) keyframes.push_back({frame.frame_index, frame.cam_from_world.Inverse()});
    }
    if (keyframes.empty()) ThrowInputError(path, "the sparse map has no keyframes");
    // n_w points from the road toward the camera: up.
    up_in_world = map.normal_in_world.normalized();
  }
  if (options.max_keyframes >= 0 && static_cast<int>(keyframes.size()) > options.max_keyframes) {
    keyframes.resize(options.max_keyframes);
  }

  // The map frame.
  MapGeoreference georeference;
  Similarity enu_from_world;
  if (!options.poses_path.empty() && options.poses_frame == PosesFrame::kEnu) {
    const std::string origin_path = reader.groundtruth_dir() + "/origin.json";
    if (reader.groundtruth_dir().empty() || !fs::exists(origin_path)) {
      throw InputError("fuse: ENU poses need the flight's groundtruth/origin.json, not found in " +
                       flight_dir);
    }
    georeference.georeferenced = true;
    georeference.origin = ReadOriginJson(origin_path);
  } else {
    std::string path = options.enu_from_world_path;
    if (path.empty() && fs::exists(out + "/enu_from_world.json")) path = out + "/enu_from_world.json";
    if (!path.empty()) {
      enu_from_world = ReadEnuFromWorld(path, &georeference.origin);
      georeference.georeferenced = true;
    }
  }
  const Eigen::Vector3d up_in_map = enu_from_world.rotation * up_in_world;
  LOG(INFO) << "fuse: " << keyframes.size() << " keyframes from " << pose_source << ", map frame "
            << (georeference.georeferenced ? "ENU" : "odometry");

  CreateDirectories(out);
  const MappingOptions& mapping = options.config.mapping;
  PlyMapWriter ply(out + "/map.ply", georeference);
  DamageDetector damage(mapping.damage, GroundFromMap(up_in_map));
  DepthFusion fusion(mapping, rig, up_in_map, {&ply, &damage});
  const StereoMatcher matcher(rig, options.config.stereo);

  // Motion stereo pairs each keyframe with a later (or earlier) one, so frames are loaded
  // through a small cache: a partner loaded ahead is reused when its own turn comes.
  const MotionStereoOptions& motion = options.config.motion_stereo;
  std::vector<Rigid3d> world_from_cams;
  for (const Keyframe& keyframe : keyframes) world_from_cams.push_back(keyframe.world_from_cam);
  KeyframeImages images([&](size_t k, StereoFrame* frame) {
    return reader.LoadFrame(keyframes[k].frame_index, frame);
  });
  // Frames further back than any partner can reach are no longer needed.
  const size_t reach = motion.enabled ? static_cast<size_t>(motion.max_partner_offset) : 0;
  // sigma_z = z^2 * scale of the rig's depth (as the fusion weighs it).
  const double rig_sigma_scale = mapping.fusion.disparity_sigma_px / (rig.fx * rig.baseline_m);

  FuseSummary summary;
  double stereo_ms = 0.0;
  ProgressReporter progress("fuse keyframes", static_cast<long>(keyframes.size()));
  // Each keyframe's dense stereo depends only on its images (and the pose only on the
  // keyframe list), so it is prepared ahead of the fusion: with more than one thread a
  // producer thread matches keyframe k+1 while this thread fuses keyframe k. The fusion
  // sees the keyframes in the same order either way, so the map does not depend on it.
  const auto prepare = [&](size_t k, PreparedKeyframe* prepared) {
    prepared->keyframe = k;
    const std::shared_ptr<const StereoFrame> loaded = images.Get(k);
    if (loaded == nullptr) return;
    const StereoFrame& frame = *loaded;
    prepared->loaded = true;
    const Timer stereo_timer;
    // The rig stereo needs no pose: the reconstruct pipeline may have computed it already.
    RigStereo rig_stereo;
    const RigStereoPrefetch* prefetch = options.prefetched_rig_stereo;
    const bool prefetched =
        prefetch != nullptr && prefetch->Get(keyframes[k].frame_index, &rig_stereo);
    if (!prefetched) {
      rig_stereo = ComputeRigStereo(matcher, frame.left_gray, frame.right_gray, options.config);
    }
    prepared->rig_prefetched = prefetched;
    // A prefetched keyframe's stereo time is the time it took on the prefetch thread.
    const double rig_ms = prefetched ? rig_stereo.ms : 0.0;
    if (!rig_stereo.ok) {
      prepared->failure = rig_stereo.failure;
      prepared->stereo_ms = rig_ms + stereo_timer.ElapsedMs();
      return;
    }
    FusionFrame& fusion_frame = prepared->frame;
    fusion_frame.keyframe_id = static_cast<int>(k);
    const Rigid3d& world_from_cam = keyframes[k].world_from_cam;
    // p_map = s R (R_wc p_cam + t_wc) + t = (R R_wc) (s p_cam) + (s R t_wc + t): a rigid
    // pose on depths scaled by s.
    fusion_frame.map_from_cam =
        Rigid3d(enu_from_world.rotation * world_from_cam.rotation,
                enu_from_world.scale * (enu_from_world.rotation * world_from_cam.translation) +
                    enu_from_world.translation);
    cv::Mat depth = rig_stereo.depth_m;
    cv::Mat confidence = rig_stereo.confidence;
    cv::Mat depth_sigma;
    double z_low = 0.0, z_median = 0.0, z_high = 0.0;
    if (motion.enabled && DepthQuantiles(depth, motion.depth_quantile, &z_low, &z_median, &z_high) &&
        rig_sigma_scale * z_median * z_median >= motion.min_rig_sigma_m) {
      const Timer motion_timer;
      const int partner =
          ChooseMotionStereoPartner(world_from_cams, static_cast<int>(k), z_median, motion);
      const std::shared_ptr<const StereoFrame> partner_frame =
          partner >= 0 ? images.Get(static_cast<size_t>(partner)) : nullptr;
      if (partner_frame != nullptr) {
        const Rigid3d partner_from_cam =
            world_from_cams[partner].Inverse() * world_from_cams[k];
        const MotionStereoDepth m = ComputeMotionStereo(
            frame.left_gray, partner_frame->left_gray, partner_from_cam, rig,
            z_low * (1.0 - motion.depth_margin), z_high * (1.0 + motion.depth_margin), motion,
            options.config.stereo);
        VLOG(1) << "motion stereo: keyframe " << k << " partner " << partner << " baseline "
                << m.baseline_m << " m, depth " << z_low << " / " << z_median << " / " << z_high
                << " m, disparities " << m.min_disparity << "+" << m.num_disparities
                << (m.vertical ? " vertical" : " horizontal") << ", valid " << m.valid_ratio
                << (m.ok ? "" : " failed: " + m.failure);
        if (m.ok) {
          CombinedDepth combined =
              CombineRigAndMotionDepth(depth, confidence, rig_sigma_scale, m, motion);
          depth = combined.depth_m;
          depth_sigma = combined.depth_sigma_m;
          confidence = combined.confidence;
          prepared->combine = combined.stats;
          prepared->partner = partner;
          prepared->baseline_m = m.baseline_m;
        } else {
          prepared->motion_failure = m.failure;
        }
      } else {
        prepared->motion_failure = "no partner keyframe";
      }
      prepared->motion_ms = motion_timer.ElapsedMs();
    }
    const double scale = enu_from_world.scale;
    fusion_frame.depth_m = scale != 1.0 ? cv::Mat(depth * scale) : depth;
    if (!depth_sigma.empty()) {
      fusion_frame.depth_sigma_m = scale != 1.0 ? cv::Mat(depth_sigma * scale) : depth_sigma;
    }
    fusion_frame.normal_in_cam = rig_stereo.normal_in_cam;
    fusion_frame.color = frame.left_color.empty() ? frame.left_gray : frame.left_color;
    fusion_frame.confidence = confidence;
    prepared->stereo_ms = rig_ms + stereo_timer.ElapsedMs();
    prepared->ok = true;
  };
  // With more than one OpenCV thread, keyframes are prepared by stereo workers (one per
  // OpenCV thread, at most kMaxStereoWorkers) while this thread fuses: the stereo of one
  // keyframe (rig + motion stereo, ~110 ms on one core) is most of the stage's work, and
  // OpenCV runs only one parallel_for_ at a time across threads, so two keyframes side by
  // side keep both cores busy where one keyframe's own parallel loops would not.
  constexpr int kMaxStereoWorkers = 4;
  const int threads = cv::getNumThreads();
  const int workers = threads > 1 ? std::min(threads, kMaxStereoWorkers) : 0;
  KeyframePipeline pipeline(keyframes.size(), prepare, workers);
  PreparedKeyframe prepared;
  DepthCombineStats combine_totals;
  int motion_keyframes = 0, rig_prefetched = 0;
  double motion_ms = 0.0, baseline_sum = 0.0;
  std::map<std::string, int> motion_failures;
  while (pipeline.Next(&prepared)) {
    // Keyframes after this one need no frame before prepared.keyframe + 1 - reach.
    if (prepared.keyframe + 1 > reach) images.ReleaseBelow(prepared.keyframe + 1 - reach);
    if (!prepared.loaded) continue;
    stereo_ms += prepared.stereo_ms;
    if (prepared.rig_prefetched) ++rig_prefetched;
    motion_ms += prepared.motion_ms;
    if (prepared.partner >= 0) {
      ++motion_keyframes;
      baseline_sum += prepared.baseline_m;
      combine_totals.agree += prepared.combine.agree;
      combine_totals.conflict += prepared.combine.conflict;
      combine_totals.motion_only += prepared.combine.motion_only;
      combine_totals.rig_only += prepared.combine.rig_only;
    } else if (!prepared.motion_failure.empty()) {
      ++motion_failures[prepared.motion_failure];
    }
    if (!prepared.ok) {
      LOG(WARNING) << "fuse: keyframe at frame " << keyframes[prepared.keyframe].frame_index
                   << ": " << prepared.failure;
      continue;
    }
    fusion.Integrate(prepared.frame);
    ++summary.num_keyframes;
    progress.Update(static_cast<long>(prepared.keyframe) + 1);
  }
  fusion.Finish();
  progress.Finish();
  ply.Commit();

  DamageStats damage_stats;
  const std::vector<DamageCandidate> candidates = damage.Candidates(&damage_stats);
  MapToGeodetic to_geodetic;
  std::shared_ptr<EnuConverter> converter;
  if (georeference.georeferenced) {
    converter = std::make_shared<EnuConverter>(georeference.origin);
    to_geodetic = [converter](const Eigen::Vector3d& p) { return converter->ToGeodetic(p); };
    WriteDamageGeoJson(out + "/damage.geojson", candidates, to_geodetic);
  }
  WriteDamageCsv(out + "/damage.csv", candidates, to_geodetic);

  const FusionStats& stats = fusion.stats();
  summary.num_points = ply.num_points();
  summary.num_damage_candidates = static_cast<int>(candidates.size());
  summary.georeferenced = georeference.georeferenced;
  const int n = std::max(1, summary.num_keyframes);
  summary.stereo_ms_per_keyframe = stereo_ms / n;
  summary.rig_prefetched_keyframes = rig_prefetched;
  summary.fusion_ms_per_keyframe = (stats.integrate_ms + stats.finish_tiles_ms) / n;
  summary.wall_s = wall.ElapsedSeconds();
  summary.peak_rss_mib = PeakRssMiB();

  nlohmann::ordered_json report;
  report["flight_dir"] = fs::absolute(flight_dir).lexically_normal().string();
  report["poses"] = pose_source;
  report["summary"] = FuseSummaryToJson(summary);
  nlohmann::ordered_json s;
  s["pixels_integrated"] = stats.pixels_integrated;
  s["pixels_rejected_depth"] = stats.pixels_rejected_depth;
  s["pixels_late"] = stats.pixels_late;
  s["hypotheses"] = stats.hypotheses;
  s["dropped_seen_once"] = stats.dropped_seen_once;
  s["dropped_unsupported"] = stats.dropped_unsupported;
  s["dropped_partial"] = stats.dropped_partial;
  s["dropped_inconsistent"] = stats.dropped_inconsistent;
  s["dropped_outlier_filter"] = stats.dropped_outlier_filter;
  s["dropped_no_surface"] = stats.dropped_no_surface;
  s["tiles_finished"] = stats.tiles_finished;
  s["max_tiles_in_memory"] = stats.max_tiles_in_memory;
  s["integrate_ms"] = stats.integrate_ms;
  s["finish_tiles_ms"] = stats.finish_tiles_ms;
  report["fusion"] = s;
  nlohmann::ordered_json ms;
  ms["keyframes"] = motion_keyframes;
  ms["mean_baseline_m"] = motion_keyframes > 0 ? baseline_sum / motion_keyframes : 0.0;
  ms["ms_per_keyframe"] = motion_ms / n;
  ms["pixels_agree"] = combine_totals.agree;
  ms["pixels_conflict"] = combine_totals.conflict;
  ms["pixels_motion_only"] = combine_totals.motion_only;
  ms["pixels_rig_only"] = combine_totals.rig_only;
  ms["failures"] = motion_failures;
  report["motion_stereo"] = ms;
  // Why the depressed regions that are not candidates were dropped, and the checks of the
  // per-tile decisions (0: the same as a detector that keeps the whole map).
  nlohmann::ordered_json d;
  d["regions"] = damage_stats.regions;
  d["rejected_small"] = damage_stats.rejected_small;
  d["rejected_border"] = damage_stats.rejected_border;
  d["rejected_noise"] = damage_stats.rejected_noise;
  d["candidates"] = damage_stats.candidates;
  d["closed_early"] = damage_stats.closed_early;
  d["points_beyond_tile"] = damage_stats.points_beyond_tile;
  d["far_noise_regions"] = damage_stats.far_noise_regions;
  d["max_tile_overhang_m"] = damage_stats.max_tile_overhang_m;
  report["damage"] = d;
  report["motion_stereo_options"] = MotionStereoOptionsToJson(motion);
  report["mapping_options"] = MappingOptionsToJson(mapping);
  WriteJsonFile(out + "/fuse_report.json", report);
  LOG(INFO) << "fuse: " << summary.num_points << " points, " << summary.num_damage_candidates
            << " damage candidates, " << summary.fusion_ms_per_keyframe << " ms/keyframe fusion, "
            << summary.stereo_ms_per_keyframe << " ms/keyframe stereo";
  return summary;
}

}  // namespace pavemap
