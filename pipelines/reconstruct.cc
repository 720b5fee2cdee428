#include "pipelines/reconstruct.h"

#include <glog/logging.h>
#include <malloc.h>

#include <ctime>
#include <filesystem>
#include <functional>
#include <future>
#include <nlohmann/json.hpp>
#include <opencv2/core/utility.hpp>

#include <algorithm>
#include <fstream>
#include <map>
#include <memory>
#include <mutex>
#include <sstream>
#include <utility>

#include "ba/run_ba.h"
#include "ba/sparse_map_io.h"
#include "core/error.h"
#include "core/timer.h"
#include "eval/alignment.h"
#include "eval/evaluate.h"
#include "eval/reference.h"
#include "eval/trajectory_metrics.h"
#include "geo/gps_log.h"
#include "io/atomic_write.h"
#include "io/flight_reader.h"
#include "io/json_file.h"
#include "io/trajectory_io.h"
#include "mapping/mapping_options.h"
#include "pavemap/version.h"
#include "pipelines/fuse_stage.h"
#include "pipelines/ground_measurer.h"
#include "pipelines/rig_stereo.h"
#include "stereo/stereo_matcher.h"
#include "stereo/stereo_options.h"
#include "vo/run_vo.h"
#include "vo/spill_file.h"
#include "vo/vo_options.h"

namespace pavemap {
namespace fs = std::filesystem;

namespace {

constexpr char kReportFile[] = "report.json";

std::string NowUtc() {
  const std::time_t now = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&now, &tm);
  char text[32];
  std::strftime(text, sizeof(text), "%Y-%m-%dT%H:%M:%SZ", &tm);
  return text;
}

nlohmann::ordered_json WarningsToJson(const std::vector<InputWarning>& warnings) {
  nlohmann::ordered_json j = nlohmann::ordered_json::array();
  for (const InputWarning& warning : warnings) {
    nlohmann::ordered_json w;
    w["file"] = warning.file;
    w["line"] = warning.line;
    w["message"] = warning.message;
    j.push_back(w);
  }
  return j;
}

// mean / median / p95 / max of per-frame times (ms), as the speed table reports them.
nlohmann::ordered_json TimingStats(std::vector<double> ms) {
  nlohmann::ordered_json j;
  j["count"] = ms.size();
  if (ms.empty()) return j;
  double sum = 0.0;
  for (double v : ms) sum += v;
  std::sort(ms.begin(), ms.end());
  const auto quantile = [&ms](double q) {
    const double position = q * (ms.size() - 1);
    const size_t below = static_cast<size_t>(position);
    const size_t above = std::min(below + 1, ms.size() - 1);
    return ms[below] + (position - below) * (ms[above] - ms[below]);
  };
  j["mean_ms"] = sum / ms.size();
  j["median_ms"] = quantile(0.5);
  j["p95_ms"] = quantile(0.95);
  j["max_ms"] = ms.back();
  return j;
}

std::string ReadWholeFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) ThrowInputError(path, "cannot open for reading");
  std::stringstream buffer;
  buffer << in.rdbuf();
  return buffer.str();
}

// Publishes a stage file under its DESIGN.md name in OUT (atomically).
void CopyFileAtomically(const std::string& from, const std::string& to) {
  WriteFileAtomically(to, ReadWholeFile(from));
}

nlohmann::ordered_json ReadOrderedJson(const std::string& path) {
  return nlohmann::ordered_json::parse(ReadWholeFile(path));
}

// Spill budget of the rig stereo prefetch: 7.3 MB per keyframe at 824x449 (depth, confidence
// and full-resolution normals), so 290 keyframes, all 231 of a 60 s flight (1 GiB held 146,
// and the second core then idled through the rest of the BA: the 60 s flight's map stage
// took 18.3 s against 16.9 s with all of them prefetched, results/speed_map.md); on longer
// flights the prefetch stops there (bounded disk, and the map stage does the rest).
constexpr uint64_t kRigStereoPrefetchBytes = 2048ull << 20;

// The frame indices of the keyframes in a sparse map, in its order.
std::vector<int> KeyframeFrames(const std::string& map_path) {
  std::vector<int> frames;
  for (const MapFrame& frame : ReadSparseMap(map_path, SparseMapParts::kFramesOnly).frames) {
    if (frame.is_keyframe) frames.push_back(frame.frame_index);
  }
  return frames;
}

// Runs the stages in order, skipping the fresh ones, and collects their report entries.
class StageRunner {
 public:
  StageRunner(const ReconstructOptions& options, std::string fingerprint, int num_frames)
      : cache_(options.output_dir, options.cache),
        fingerprint_(std::move(fingerprint)),
        num_frames_(num_frames) {}

  // `body` writes the outputs (atomically) and returns the stage's summary. Returns the key.
  std::string Run(Stage stage, const nlohmann::ordered_json& stage_options,
                  const std::vector<std::string>& upstream_keys,
                  const std::vector<std::string>& outputs,
                  const std::function<nlohmann::ordered_json()>& body) {
    const std::string key =
        StageCache::MakeKey(stage, fingerprint_, stage_options, upstream_keys);
    nlohmann::ordered_json entry;
    if (cache_.IsFresh(stage, key)) {
      LOG(INFO) << "stage " << ToString(stage) << ": up to date (key " << key << "), skipped";
      entry["ran"] = false;
      entry["key"] = key;
      entry["summary"] = cache_.Summary(stage);
    } else {
      LOG(INFO) << "stage " << ToString(stage) << ": running (key " << key << ")";
      cache_.Invalidate(stage);
      const Timer timer;
      nlohmann::ordered_json summary = body();
      // Give the stage's freed heap back before the next stage. The malloc settings of
      // main.cc (256 MiB trim threshold, 64 MiB top pad per arena) keep freed memory for the
      // stage's own reuse; kept across stages, the next stage's peak stacks on the previous
      // one's (×10 flight: map stage 403 MiB alone, 650 MiB after the vo and ba stages).
      malloc_trim(0);
      const double wall_s = timer.ElapsedSeconds();
      summary["wall_s"] = wall_s;
      summary["ms_per_frame"] = num_frames_ > 0 ? 1e3 * wall_s / num_frames_ : 0.0;
      cache_.Record(stage, key, outputs, summary);
      entry["ran"] = true;
      entry["key"] = key;
      entry["summary"] = summary;
      LOG(INFO) << "stage " << ToString(stage) << ": done in " << wall_s << " s";
    }
    stages_[ToString(stage)] = entry;
    return key;
  }

  const nlohmann::ordered_json& stages() const { return stages_; }

  // Whether Run would skip the stage (to start a background stage's work early).
  bool IsFresh(Stage stage, const nlohmann::ordered_json& stage_options,
               const std::vector<std::string>& upstream_keys) const {
    return cache_.IsFresh(stage,
                          StageCache::MakeKey(stage, fingerprint_, stage_options, upstream_keys));
  }

 private:
  StageCache cache_;
  std::string fingerprint_;
  int num_frames_;
  nlohmann::ordered_json stages_ = nlohmann::ordered_json::object();
};

}  // namespace

void ReconstructOptions::Check() const {
  if (flight_dir.empty()) throw InputError("reconstruct: the flight directory is required");
  // A wrong flight path is the most common mistake: name it before anything else.
  if (!std::filesystem::is_directory(flight_dir)) {
    ThrowInputError(flight_dir, std::filesystem::exists(flight_dir) ? "is not a directory"
                                                                    : "no such flight directory");
  }
  if (output_dir.empty()) throw InputError("reconstruct: the output directory (-o) is required");
  if (method.empty()) throw InputError("reconstruct: --method must not be empty");
  if (num_threads < 0) throw InputError("reconstruct: --threads must be >= 0");
  config.Check();
}

std::string ConfigHash(const PipelineConfig& config) {
  return HashJson(PipelineConfigToJson(config));
}

bool IsReconstructionFinished(const std::string& output_dir, const std::string& config_hash,
                              const std::string& method, const std::string& input_fingerprint,
                              std::string* reason) {
  const std::string path = output_dir + "/" + kReportFile;
  std::error_code error;
  if (!fs::exists(path, error)) {
    *reason = "no " + path;
    return false;
  }
  nlohmann::json report;
  try {
    report = ReadJsonFile(path);
  } catch (const InputError& e) {
    *reason = e.what();
    return false;
  }
  if (!report.is_object() || report.value("status", std::string()) != "ok") {
    *reason = path + ": status is not ok";
  } else if (report.value("config_hash", std::string()) != config_hash) {
    *reason = path + ": made with another configuration";
  } else if (report.value("method", std::string()) != method) {
    *reason = path + ": made for another method";
  } else if (report.value("input_fingerprint", std::string()) != input_fingerprint) {
    *reason = path + ": the flight's files changed since";
  } else {
    reason->clear();
    return true;
  }
  return false;
}

void RunReconstruct(const ReconstructOptions& options) {
  options.Check();
  const Timer total_timer;
  const std::string started = NowUtc();
  if (options.num_threads > 0) cv::setNumThreads(options.num_threads);

  FlightReader reader(options.flight_dir, options.config.input);
  LOG(INFO) << "flight " << options.flight_dir << ": " << reader.num_frames() << " frames, layout "
            << ToString(reader.layout());
  if (IsRamBackedDirectory(SpillDirectory())) {
    // The VO's paged keyframes and frame records and the map stage's prefetched stereo go to
    // unlinked files there: on tmpfs they take memory (not counted in peak_rss_mib).
    LOG(WARNING) << "reconstruct: the temporary directory " << SpillDirectory()
                 << " is RAM-backed (tmpfs): the files pavemap spills to take memory there"
                    " (the rig-stereo prefetch then keeps to 64 MiB); set TMPDIR to a"
                    " directory on disk to keep memory bounded on long flights";
  }
  // The GPS log is read now, not first by the eval stage after the VO and the BA: under the
  // strict policy a bad row stops the run before that work, and its skipped rows, gaps and
  // uncovered ends are reported from the start (and in report.json).
  std::vector<InputWarning> input_warnings = reader.warnings();
  if (!reader.gps_path().empty()) {
    std::vector<InputWarning> gps_warnings;
    const double gps_from_frame_s = options.config.evaluation.time_offset_s;
    ReadFlightGpsCsv(reader.gps_path(), options.config.input.bad_gps_row_policy,
                     reader.frames().front().timestamp_s + gps_from_frame_s,
                     reader.frames().back().timestamp_s + gps_from_frame_s, &gps_warnings);
    for (const InputWarning& warning : gps_warnings) {
      LOG(WARNING) << ToString(warning);
    }
    input_warnings.insert(input_warnings.end(), gps_warnings.begin(), gps_warnings.end());
  }
  // Likewise the ground truth (synthetic flights): a malformed file stops the run here.
  if (!reader.groundtruth_poses_path().empty()) ReadTumTrajectory(reader.groundtruth_poses_path());
  CreateDirectories(options.output_dir);
  // report.json marks a complete run: it goes first and comes back last.
  std::error_code error;
  fs::remove(options.output_dir + "/" + kReportFile, error);

  const std::string fingerprint = FingerprintDirectory(options.flight_dir);
  WriteJsonFile(options.output_dir + "/config_used.json", PipelineConfigToJson(options.config));

  StageRunner runner(options, fingerprint, reader.num_frames());

  const std::string out = options.output_dir;
  const PipelineConfig& config = options.config;
  const std::string flight_name =
      !options.flight_name.empty()
          ? options.flight_name
          : fs::absolute(options.flight_dir).lexically_normal().filename().string();

  // --- vo: one streaming pass over the frames. The per-frame stereo work is the light ground
  // normal path (SGBM on the half-resolution pair + plane fit + photometric refinement);
  // full-resolution dense depth is computed only at keyframes, by the map stage.
  nlohmann::ordered_json vo_options;
  vo_options["input"] = PipelineConfigToJson(config)["input"];
  vo_options["stereo"] = StereoOptionsToJson(config.stereo);
  vo_options["vo"] = VoOptionsToJson(config.vo);
  const std::string vo_dir = out + "/vo";
  const std::string vo_key = runner.Run(
      Stage::kVo, vo_options, {},
      {"vo/" + std::string(kSparseMapFileName), "vo/trajectory.tum", "vo/keyframes.tum",
       "vo/" + std::string(kVoReportFileName)},
      [&] {
        const StereoMatcher matcher(reader.rig(), config.stereo);
        // RunVo measures the grounds on other threads (several frames at once), so the
        // timings are collected under a lock; their statistics do not depend on the order.
        std::mutex ground_mutex;
        std::vector<double> ground_ms;
        int num_valid_normals = 0;
        VoRunOptions run;
        run.flight_dir = options.flight_dir;
        run.output_dir = vo_dir;
        run.input = config.input;
        run.vo = config.vo;
        const VoRunSummary summary = RunVo(
            run, nullptr, [&](const cv::Mat& left_gray, const cv::Mat& right_gray) {
              const Timer timer;
              const FrameGroundNormal ground = MeasureGround(matcher, left_gray, right_gray);
              const double elapsed_ms = timer.ElapsedMs();
              const std::lock_guard<std::mutex> lock(ground_mutex);
              ground_ms.push_back(elapsed_ms);
              if (ground.valid) ++num_valid_normals;
              return ground;
            });
        const nlohmann::ordered_json vo_report =
            ReadOrderedJson(vo_dir + "/" + kVoReportFileName);
        std::vector<double> features_ms, tracking_ms, mapping_ms;
        const nlohmann::ordered_json& report = vo_report.contains("report") ? vo_report["report"] : vo_report;
        if (report.contains("frames")) {
          for (const auto& frame : report["frames"]) {
            features_ms.push_back(frame.value("features_ms", 0.0));
            tracking_ms.push_back(frame.value("tracking_ms", 0.0));
            mapping_ms.push_back(frame.value("mapping_ms", 0.0));
          }
        }
        nlohmann::ordered_json j;
        j["num_frames"] = summary.num_frames;
        j["num_loaded"] = summary.num_loaded;
        j["num_tracked"] = summary.num_tracked;
        j["num_keyframes"] = summary.num_keyframes;
        j["num_gaps"] = summary.num_gaps;
        // Without the VO's normal factor only the keyframes are measured (RunVo).
        j["num_ground_normals_measured"] = static_cast<int>(ground_ms.size());
        j["num_valid_ground_normals"] = num_valid_normals;
        j["ground_normal"] = TimingStats(ground_ms);
        j["features"] = TimingStats(features_ms);
        j["tracking"] = TimingStats(tracking_ms);
        j["local_mapping"] = TimingStats(mapping_ms);
        j["tracking_gaps"] = report.contains("gaps") ? report["gaps"] : nlohmann::ordered_json::array();
        return j;
      });

  // --- ba: full normal-constrained BA over every keyframe, then the non-keyframes.
  nlohmann::ordered_json ba_options;
  ba_options["ba"] = BaOptionsToJson(config.ba);
  const std::string ba_dir = out + "/ba";
  // The BA's solve is single-threaded, and the map stage's rig stereo needs the keyframes'
  // images but not their poses: it starts on the idle core now (only with more than one
  // thread, and only when the BA runs: the map stage then runs too). Not during the VO:
  // there the cores are busy, and even at idle priority the stereo slowed the VO by more
  // than it saved the map stage (cache and memory bandwidth; one run on the 60 s flight:
  // vo 31 -> 40 s).
  std::unique_ptr<RigStereoPrefetch> rig_stereo;
  if (cv::getNumThreads() > 1 && !runner.IsFresh(Stage::kBa, ba_options, {vo_key})) {
    rig_stereo = std::make_unique<RigStereoPrefetch>(options.flight_dir, config,
                                                     kRigStereoPrefetchBytes);
    for (const int frame_index : KeyframeFrames(vo_dir + "/" + kSparseMapFileName)) {
      rig_stereo->Add(frame_index);
    }
  }
  const std::string ba_key = runner.Run(
      Stage::kBa, ba_options, {vo_key},
      {"ba/" + std::string(kOptimisedSparseMapFileName), "trajectory.tum", "keyframes.tum",
       "ba/ba_report.json"},
      [&] {
        CreateDirectories(ba_dir);
        BaRunOptions run;
        run.directory = ba_dir;
        run.input_map = vo_dir + "/" + kSparseMapFileName;
        run.ba = config.ba;
        if (options.num_threads > 0) run.ba.num_threads = options.num_threads;
        run.measure_ground = FlightGroundMeasurer(options.flight_dir, config);
        const BaSummary summary = RunBa(run);
        CopyFileAtomically(ba_dir + "/trajectory.tum", out + "/trajectory.tum");
        CopyFileAtomically(ba_dir + "/keyframes.tum", out + "/keyframes.tum");
        return BaSummaryToJson(summary);
      });

  // --- eval: against gps.csv when the flight has one, else against ground-truth poses.
  const std::string gps_path = reader.gps_path();
  const std::string groundtruth_path = reader.groundtruth_poses_path();
  const std::string reference_path = !gps_path.empty() ? gps_path : groundtruth_path;
  nlohmann::ordered_json eval_options;
  eval_options["evaluation"] = EvalOptionsToJson(config.evaluation);
  eval_options["method"] = options.method;
  eval_options["flight_name"] = flight_name;
  eval_options["reference"] = reference_path;
  std::vector<std::string> eval_outputs = {"eval/metrics.json"};
  if (!gps_path.empty()) {
    eval_outputs.push_back("trajectory_enu.tum");
    eval_outputs.push_back("enu_from_world.json");
  }
  if (!gps_path.empty() && !groundtruth_path.empty()) {
    eval_outputs.push_back("eval_groundtruth/metrics.json");
  }
  std::string eval_key;
  if (!reference_path.empty()) {
    eval_key = runner.Run(Stage::kEval, eval_options, {ba_key}, eval_outputs, [&] {
      nlohmann::ordered_json j;
      const auto evaluate = [&](const std::string& reference, const std::string& dir) {
        EvaluateOptions run;
        run.estimates = {{options.method, out + "/trajectory.tum", ""}};
        run.reference_path = reference;
        run.output_dir = dir;
        run.flight_name = flight_name;
        run.eval = config.evaluation;
        run.gps_policy = config.input.bad_gps_row_policy;
        run.plots = false;  // the plots stage
        const FlightEvaluation evaluation = RunEvaluate(run);
        const EstimateEvaluation& estimate = evaluation.estimates.front();
        nlohmann::ordered_json e;
        e["reference"] = reference;
        e["num_used"] = estimate.num_used;
        e["ate_horizontal_mean_m"] = estimate.ate_horizontal.mean;
        e["ate_horizontal_rmse_m"] = estimate.ate_horizontal.rmse;
        e["rde_mean_m"] = estimate.rde_stats.mean;
        e["warnings"] = WarningsToJson(evaluation.warnings);
        return e;
      };
      j["eval"] = evaluate(reference_path, out + "/eval");
      if (!gps_path.empty() && !groundtruth_path.empty()) {
        j["eval_groundtruth"] = evaluate(groundtruth_path, out + "/eval_groundtruth");
      }
      if (!gps_path.empty()) {
        // enu_from_world for the map, fitted exactly as the evaluation fits it.
        std::vector<InputWarning> warnings;
        const ReferenceTrajectory reference =
            LoadGpsReference(gps_path, {}, config.input.bad_gps_row_policy, &warnings);
        const std::vector<StampedPose> trajectory = ReadTumTrajectory(out + "/trajectory.tum");
        const PointAlignment fit =
            AlignTrajectoryToReference(trajectory, reference, config.evaluation);
        std::vector<StampedPose> enu = trajectory;
        for (StampedPose& pose : enu) {
          pose.pose = fit.target_from_source.TransformPose(pose.pose);
        }
        WriteTumTrajectory(out + "/trajectory_enu.tum", enu);
        nlohmann::ordered_json alignment;
        const Sim3d& s = fit.target_from_source;
        alignment["scale"] = s.scale;
        alignment["rotation_xyzw"] = {s.rotation.x(), s.rotation.y(), s.rotation.z(),
                                      s.rotation.w()};
        alignment["translation"] = {s.translation.x(), s.translation.y(), s.translation.z()};
        alignment["num_points"] = fit.num_points;
        alignment["rms_residual_m"] = fit.rms_residual_m;
        alignment["origin_lat_lon_alt"] = {reference.origin.latitude_deg,
                                           reference.origin.longitude_deg,
                                           reference.origin.altitude_m};
        WriteJsonFile(out + "/enu_from_world.json", alignment);
        j["enu_from_world"] = alignment;
      }
      return j;
    });
  } else {
    LOG(INFO) << "stage eval: the flight has neither gps.csv nor ground truth; skipped";
  }


  // --- plots (started here, recorded after the map): scripts/plot_evaluation.py over eval/
  // (optional: needs python3 + matplotlib). It needs only eval/, so the Python process runs
  // beside the map stage instead of adding its start-up (~1-2 s) to the wall time.
  const auto run_plots = [out] {
    const Timer timer;
    nlohmann::ordered_json j;
    std::string message;
    j["ok"] = RunEvaluationPlots(out + "/eval", &message);
    if (!j["ok"].get<bool>()) {
      LOG(WARNING) << "plots: " << message;
      j["message"] = message;
    }
    j["plot_wall_s"] = timer.ElapsedSeconds();
    return j;
  };
  std::future<nlohmann::ordered_json> background_plots;
  if (!eval_key.empty() && !runner.IsFresh(Stage::kPlots, nlohmann::ordered_json::object(), {eval_key})) {
    background_plots = std::async(std::launch::async, run_plots);
  }

  // --- map: full-resolution dense stereo at the keyframes only, fused with the optimised
  // poses (in local ENU when the flight has GPS) into map.ply, plus the damage candidates.
  {
    nlohmann::ordered_json map_options;
    map_options["input"] = PipelineConfigToJson(config)["input"];
    map_options["stereo"] = StereoOptionsToJson(config.stereo);
    map_options["mapping"] = MappingOptionsToJson(config.mapping);
    const bool georeferenced = !gps_path.empty();
    std::vector<std::string> map_outputs = {"map.ply", "damage.csv", "fuse_report.json"};
    if (georeferenced) map_outputs.push_back("damage.geojson");
    std::vector<std::string> upstream = {ba_key};
    if (georeferenced) upstream.push_back(eval_key);
    runner.Run(Stage::kMap, map_options, upstream, map_outputs, [&] {
      FuseOptions run;
      run.output_dir = out;
      run.flight_dir = options.flight_dir;
      run.sparse_map_path = ba_dir + "/" + kOptimisedSparseMapFileName;
      if (georeferenced) run.enu_from_world_path = out + "/enu_from_world.json";
      run.config = config;
      if (rig_stereo != nullptr) {
        rig_stereo->Stop();
        // The prefetch thread's heap (its stereo's buffers) is free now; kept, it would sit
        // under the map stage's own peak (x10 flight: 481 instead of 413 MiB).
        malloc_trim(0);
        run.prefetched_rig_stereo = rig_stereo.get();
        LOG(INFO) << "map: the rig stereo of " << rig_stereo->num_prefetched()
                  << " keyframes was computed during the BA";
      }
      return FuseSummaryToJson(RunFuse(run));
    });
  }
  rig_stereo.reset();  // its temporary file

  // --- plots: recorded now; its wall_s is what it added after the map stage (the wait),
  // plot_wall_s the Python process's own time.
  if (!eval_key.empty()) {
    runner.Run(Stage::kPlots, nlohmann::ordered_json::object(), {eval_key}, {}, [&] {
      return background_plots.valid() ? background_plots.get() : run_plots();
    });
  }

  nlohmann::ordered_json report;
  report["status"] = "ok";
  report["method"] = options.method;
  report["flight_dir"] = fs::absolute(options.flight_dir).lexically_normal().string();
  report["output_dir"] = fs::absolute(options.output_dir).lexically_normal().string();
  report["layout"] = ToString(reader.layout());
  report["num_frames"] = reader.num_frames();
  report["config_hash"] = ConfigHash(options.config);
  report["input_fingerprint"] = fingerprint;
  report["pavemap_version"] = std::string(PAVEMAP_VERSION) + " (git " + PAVEMAP_GIT_REVISION + ")";
  report["threads"] = options.num_threads > 0 ? options.num_threads : cv::getNumThreads();
  report["started"] = started;
  report["finished"] = NowUtc();
  report["wall_s"] = total_timer.ElapsedSeconds();
  report["frames_per_s"] =
      report["wall_s"].get<double>() > 0 ? reader.num_frames() / report["wall_s"].get<double>()
                                         : 0.0;
  report["peak_rss_mib"] = PeakRssMiB();
  report["stages"] = runner.stages();
  const nlohmann::ordered_json& vo_summary = runner.stages()["vo"]["summary"];
  report["tracking_gaps"] = vo_summary.contains("tracking_gaps")
                                ? vo_summary["tracking_gaps"]
                                : nlohmann::ordered_json::array();
  report["warnings"] = WarningsToJson(input_warnings);
  WriteJsonFile(options.output_dir + "/" + kReportFile, report);
}

}  // namespace pavemap
