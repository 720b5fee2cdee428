#include "pipelines/reconstruct.h"

#include <glog/logging.h>

#include <ctime>
#include <filesystem>
#include <functional>
#include <nlohmann/json.hpp>
#include <opencv2/core/utility.hpp>

#include "core/error.h"
#include "core/timer.h"
#include "io/atomic_write.h"
#include "io/flight_reader.h"
#include "io/json_file.h"
#include "pavemap/version.h"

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

 private:
  StageCache cache_;
  std::string fingerprint_;
  int num_frames_;
  nlohmann::ordered_json stages_ = nlohmann::ordered_json::object();
};

}  // namespace

void ReconstructOptions::Check() const {
  if (flight_dir.empty()) throw InputError("reconstruct: the flight directory is required");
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
  CreateDirectories(options.output_dir);
  // report.json marks a complete run: it goes first and comes back last.
  std::error_code error;
  fs::remove(options.output_dir + "/" + kReportFile, error);

  const std::string fingerprint = FingerprintDirectory(options.flight_dir);
  WriteJsonFile(options.output_dir + "/config_used.json", PipelineConfigToJson(options.config));

  StageRunner runner(options, fingerprint, reader.num_frames());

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
  report["warnings"] = WarningsToJson(reader.warnings());
  WriteJsonFile(options.output_dir + "/" + kReportFile, report);
}

}  // namespace pavemap
