#include "eval/evaluate.h"

#include <glog/logging.h>
#include <sys/wait.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <stdexcept>

#include "eval/tables.h"
#include "io/atomic_write.h"
#include "io/csv.h"
#include "io/json_file.h"
#include "pavemap/version.h"

#ifndef PAVEMAP_SCRIPTS_DIR
#define PAVEMAP_SCRIPTS_DIR "scripts"
#endif

namespace pavemap {
namespace {

constexpr const char* kMetricsFormat = "pavemap-eval-1";

// The metrics that get a table, in table order.
struct MetricSpec {
  const char* key;
  const char* title;
  const char* unit;
  const char* csv_file;    // per-sample file with the errors
  const char* csv_column;  // its column
  const char* empty_note;  // why the metric can have no samples (nullptr: nothing to add)
};

// evo's rule for RPE pairs (SelectRpePairs, docs/evaluation.md): a pair joins two successive
// crossings of rpe_delta within a segment, so a segment shorter than twice rpe_delta has none.
constexpr const char kRpeEmptyNote[] =
    "RPE pairs join successive crossings of `evaluation.rpe_delta` (travelled path by default) "
    "within a segment, as evo_rpe selects them: a flight shorter than twice that has none.";
const MetricSpec kMetrics[] = {
    {"ate_horizontal", "ATE horizontal", "m", "ate.csv", "ate_horizontal_m", nullptr},
    {"rde", "RDE", "m", "rde.csv", "rde_m", nullptr},
    {"ate_3d", "ATE 3-D", "m", "ate.csv", "ate_3d_m", nullptr},
    {"ate_vertical", "ATE vertical", "m", "ate.csv", "ate_vertical_m", nullptr},
    {"rpe_translation", "RPE translation", "m", "rpe.csv", "translation_m", kRpeEmptyNote},
    {"rpe_rotation", "RPE rotation", "deg", "rpe.csv", "rotation_deg", kRpeEmptyNote},
};

const ErrorStatistics* StatisticsOf(const EstimateEvaluation& e, const std::string& key) {
  if (key == "ate_horizontal") return &e.ate_horizontal;
  if (key == "ate_3d") return &e.ate_3d;
  if (key == "ate_vertical") return &e.ate_vertical;
  if (key == "rde") return &e.rde_stats;
  if (key == "rpe_translation") return e.has_rpe ? &e.rpe_translation : nullptr;
  if (key == "rpe_rotation") return e.has_rpe ? &e.rpe_rotation_deg : nullptr;
  return nullptr;
}

std::vector<double> SamplesOf(const EstimateEvaluation& e, const std::string& key) {
  std::vector<double> samples;
  if (key == "ate_horizontal") return e.ate_horizontal_m;
  if (key == "ate_3d") return e.ate_3d_m;
  if (key == "ate_vertical") return e.ate_vertical_m;
  if (key == "rde") {
    for (const RdePair& p : e.rde) samples.push_back(p.error_m);
  }
  if (key == "rpe_translation") {
    for (const RpePair& p : e.rpe) samples.push_back(p.translation_m);
  }
  if (key == "rpe_rotation") {
    for (const RpePair& p : e.rpe) samples.push_back(p.rotation_deg);
  }
  return samples;
}

std::string Join(const std::string& dir, const char* name) {
  return (std::filesystem::path(dir) / name).string();
}

// Tables of every metric that has at least one cell.
void WriteTables(const std::string& output_dir, const std::vector<MetricTable>& tables) {
  std::string all_markdown;
  for (const MetricTable& table : tables) {
    if (table.methods().empty()) continue;
    all_markdown += table.ToMarkdown() + "\n";
  }
  WriteFileAtomically(Join(output_dir, "tables.md"), all_markdown);
}

void WriteTableFiles(const std::string& output_dir, const char* key, const MetricTable& table) {
  const std::string stem = std::string("table_") + key;
  WriteFileAtomically(Join(output_dir, (stem + ".md").c_str()), table.ToMarkdown());
  WriteFileAtomically(Join(output_dir, (stem + ".csv").c_str()), table.ToCsv());
  WriteFileAtomically(Join(output_dir, (stem + ".tex").c_str()), table.ToLatex());
}

std::string Number(double value, const char* format = "%.12g") {
  char text[64];
  std::snprintf(text, sizeof(text), format, value);
  return text;
}

std::string ShellQuote(const std::string& text) {
  std::string quoted = "'";
  for (char c : text) {
    if (c == '\'') {
      quoted += "'\\''";
    } else {
      quoted += c;
    }
  }
  return quoted + "'";
}

nlohmann::ordered_json EstimateToJson(const EstimateEvaluation& e) {
  nlohmann::ordered_json j;
  j["name"] = e.name;
  j["source"] = e.source;
  nlohmann::ordered_json& a = j["association"];
  a["estimate_poses"] = e.num_estimate_poses;
  a["reference_samples"] = e.num_reference;
  a["used"] = e.num_used;
  a["dropped_outside_estimate"] = e.num_outside;
  a["dropped_in_estimate_gaps"] = e.num_in_gaps;
  a["estimate_gaps"] = e.num_gaps;
  a["segments"] = e.num_segments;
  nlohmann::ordered_json& s = j["alignment"];
  const Sim3d& t = e.fit.target_from_source;
  s["type"] = ToString(e.alignment);
  s["frames"] = "reference_from_estimate";
  s["samples"] = e.fit.num_points;
  s["scale"] = t.scale;
  s["rotation_xyzw"] = {t.rotation.x(), t.rotation.y(), t.rotation.z(), t.rotation.w()};
  s["translation_m"] = {t.translation.x(), t.translation.y(), t.translation.z()};
  s["spread_ratio"] = e.fit.spread_ratio;
  s["rms_residual_m"] = e.fit.rms_residual_m;
  nlohmann::ordered_json& m = j["metrics"];
  for (const MetricSpec& spec : kMetrics) {
    const ErrorStatistics* statistics = StatisticsOf(e, spec.key);
    if (statistics == nullptr) continue;
    nlohmann::ordered_json entry;
    entry["unit"] = spec.unit;
    const nlohmann::ordered_json values = StatisticsToJson(*statistics);
    for (auto it = values.begin(); it != values.end(); ++it) entry[it.key()] = it.value();
    m[spec.key] = entry;
  }
  j["files"] = {{"ate", "ate.csv"}, {"rde", "rde.csv"}, {"rpe", "rpe.csv"}};
  return j;
}

void WriteSampleCsvs(const std::string& output_dir, const FlightEvaluation& evaluation) {
  WriteFileAtomically(Join(output_dir, "ate.csv"), [&](std::ostream& out) {
    out << "estimate,timestamp_s,segment,estimate_x_m,estimate_y_m,estimate_z_m,reference_x_m,"
           "reference_y_m,reference_z_m,ate_horizontal_m,ate_3d_m,ate_vertical_m\n";
    for (const EstimateEvaluation& e : evaluation.estimates) {
      for (size_t k = 0; k < e.timestamps_s.size(); ++k) {
        const Eigen::Vector3d& p = e.estimate_aligned[k];
        const Eigen::Vector3d& g = e.reference_positions[k];
        out << e.name << ',' << Number(e.timestamps_s[k], "%.9f") << ',' << e.segments[k];
        for (double v : {p.x(), p.y(), p.z(), g.x(), g.y(), g.z(), e.ate_horizontal_m[k],
                         e.ate_3d_m[k], e.ate_vertical_m[k]}) {
          out << ',' << Number(v);
        }
        out << '\n';
      }
    }
  });
  WriteFileAtomically(Join(output_dir, "rde.csv"), [&](std::ostream& out) {
    out << "estimate,timestamp_i_s,timestamp_j_s,estimate_distance_m,reference_distance_m,rde_m\n";
    for (const EstimateEvaluation& e : evaluation.estimates) {
      for (const RdePair& p : e.rde) {
        out << e.name << ',' << Number(e.timestamps_s[p.i], "%.9f") << ','
            << Number(e.timestamps_s[p.j], "%.9f") << ',' << Number(p.estimate_distance_m) << ','
            << Number(p.reference_distance_m) << ',' << Number(p.error_m) << '\n';
      }
    }
  });
  WriteFileAtomically(Join(output_dir, "rpe.csv"), [&](std::ostream& out) {
    out << "estimate,timestamp_i_s,timestamp_j_s,translation_m,rotation_deg\n";
    for (const EstimateEvaluation& e : evaluation.estimates) {
      for (const RpePair& p : e.rpe) {
        out << e.name << ',' << Number(e.timestamps_s[p.i], "%.9f") << ','
            << Number(e.timestamps_s[p.j], "%.9f") << ',' << Number(p.translation_m) << ','
            << Number(p.rotation_deg) << '\n';
      }
    }
  });
}

// Estimate names become CSV cells and table headers: keep them to a safe alphabet.
void CheckEstimateName(const std::string& name) {
  if (name.empty()) throw std::invalid_argument("estimate name must not be empty");
  for (char c : name) {
    if (c == ',' || c == '"' || c == '\n' || c == '|' || c == '=') {
      throw std::invalid_argument("estimate name '" + name +
                                  "' must not contain , \" | = or a newline");
    }
  }
}

}  // namespace

void EvaluateOptions::Check() const {
  if (estimates.empty()) {
    throw std::invalid_argument("at least one estimate is needed (--estimate NAME=FILE)");
  }
  std::set<std::string> names;
  for (const EstimateInput& input : estimates) {
    CheckEstimateName(input.name);
    if (!names.insert(input.name).second) {
      throw std::invalid_argument("estimate name '" + input.name + "' is given twice");
    }
    if (input.path.empty()) {
      throw std::invalid_argument("estimate '" + input.name + "' has no file");
    }
  }
  if (reference_path.empty()) {
    throw std::invalid_argument("a reference is needed (gps.csv or ground-truth poses)");
  }
  if (output_dir.empty()) throw std::invalid_argument("an output directory is needed");
  eval.Check();
}

std::string FlightNameFromReference(const std::string& reference_path) {
  std::filesystem::path parent =
      std::filesystem::absolute(std::filesystem::path(reference_path)).parent_path();
  if (parent.filename() == "groundtruth") parent = parent.parent_path();
  const std::string name = parent.filename().string();
  return name.empty() ? "flight" : name;
}

FlightEvaluation RunEvaluate(const EvaluateOptions& options) {
  try {
    options.Check();
  } catch (const std::invalid_argument& error) {
    throw InputError(std::string("evaluate: ") + error.what());
  }
  FlightEvaluation evaluation;
  evaluation.options = options.eval;
  evaluation.flight_name = options.flight_name.empty()
                               ? FlightNameFromReference(options.reference_path)
                               : options.flight_name;
  evaluation.reference =
      LoadReference(options.reference_path, options.reference_timestamps_path,
                    options.eval.enu_origin, options.gps_policy, &evaluation.warnings);
  LOG(INFO) << "evaluate: reference " << options.reference_path << " ("
            << evaluation.reference.poses.size() << " samples, "
            << (evaluation.reference.has_orientation ? "poses" : "GPS positions") << "), "
            << options.estimates.size() << " estimate(s), alignment "
            << ToString(options.eval.alignment);
  for (const EstimateInput& input : options.estimates) {
    const std::vector<StampedPose> poses = LoadTrajectory(input.path, input.timestamps_path);
    evaluation.estimates.push_back(
        EvaluateEstimate(poses, input.name, input.path, evaluation.reference, options.eval));
    const EstimateEvaluation& e = evaluation.estimates.back();
    LOG(INFO) << "evaluate: " << e.name << ": " << e.num_used << "/" << e.num_reference
              << " reference samples used (" << e.num_outside << " outside the estimate, "
              << e.num_in_gaps << " in " << e.num_gaps << " estimate gap(s)); ATE horizontal "
              << "RMSE " << FormatLength(e.ate_horizontal.rmse) << ", 3-D RMSE "
              << FormatLength(e.ate_3d.rmse) << ", RDE mean " << FormatLength(e.rde_stats.mean);
  }
  WriteFlightEvaluation(options.output_dir, evaluation, options.plots);
  return evaluation;
}

void WriteFlightEvaluation(const std::string& output_dir, const FlightEvaluation& evaluation,
                           bool plots) {
  CreateDirectories(output_dir);
  nlohmann::ordered_json j;
  j["format"] = kMetricsFormat;
  j["pavemap_version"] = std::string(PAVEMAP_VERSION) + " (git " + PAVEMAP_GIT_REVISION + ")";
  j["flight"] = evaluation.flight_name;
  nlohmann::ordered_json& r = j["reference"];
  const ReferenceTrajectory& reference = evaluation.reference;
  r["source"] = reference.source;
  r["kind"] = reference.has_orientation ? "poses" : "gps";
  r["samples"] = reference.poses.size();
  r["frame"] = reference.is_enu ? "enu" : "reference";
  if (reference.has_origin) {
    r["enu_origin"] = {{"latitude_deg", reference.origin.latitude_deg},
                       {"longitude_deg", reference.origin.longitude_deg},
                       {"altitude_m", reference.origin.altitude_m}};
  }
  j["options"] = EvalOptionsToJson(evaluation.options);
  j["estimates"] = nlohmann::ordered_json::array();
  for (const EstimateEvaluation& e : evaluation.estimates) j["estimates"].push_back(EstimateToJson(e));
  j["warnings"] = nlohmann::ordered_json::array();
  for (const InputWarning& w : evaluation.warnings) {
    j["warnings"].push_back({{"file", w.file}, {"line", w.line}, {"message", w.message}});
  }
  WriteSampleCsvs(output_dir, evaluation);

  std::vector<MetricTable> tables;
  for (const MetricSpec& spec : kMetrics) {
    MetricTable table(spec.title, spec.unit);
    if (spec.empty_note != nullptr) table.set_empty_note(spec.empty_note);
    for (const EstimateEvaluation& e : evaluation.estimates) {
      const ErrorStatistics* statistics = StatisticsOf(e, spec.key);
      if (statistics == nullptr) continue;
      const std::vector<double> samples = SamplesOf(e, spec.key);
      table.Add(evaluation.flight_name, e.name, *statistics, &samples);
    }
    if (!table.methods().empty()) WriteTableFiles(output_dir, spec.key, table);
    tables.push_back(std::move(table));
  }
  WriteTables(output_dir, tables);
  // metrics.json last: its presence says the directory is complete (merge relies on it).
  WriteJsonFile(Join(output_dir, "metrics.json"), j);
  if (plots) {
    std::string message;
    if (RunEvaluationPlots(output_dir, &message)) {
      LOG(INFO) << "evaluate: " << message;
    } else {
      LOG(WARNING) << "evaluate: no plots: " << message;
    }
  }
}

void RunMergeEvaluations(const MergeOptions& options) {
  if (options.input_dirs.empty()) {
    throw InputError("evaluate --merge: give at least one directory with a metrics.json");
  }
  if (options.output_dir.empty()) throw InputError("evaluate --merge: an output directory is needed");
  std::vector<MetricTable> tables;
  for (const MetricSpec& spec : kMetrics) {
    tables.emplace_back(spec.title, spec.unit);
    if (spec.empty_note != nullptr) tables.back().set_empty_note(spec.empty_note);
  }
  nlohmann::ordered_json merged;
  merged["format"] = "pavemap-eval-merge-1";
  merged["flights"] = nlohmann::ordered_json::array();
  for (const std::string& dir : options.input_dirs) {
    const std::string metrics_path = Join(dir, "metrics.json");
    const nlohmann::json metrics = ReadJsonFile(metrics_path);
    if (!metrics.is_object() || metrics.value("format", "") != kMetricsFormat) {
      ThrowInputError(metrics_path, std::string("not a pavemap evaluation (expected \"format\": \"") +
                                        kMetricsFormat + "\")");
    }
    if (!metrics.contains("flight") || !metrics["flight"].is_string() ||
        !metrics.contains("estimates") || !metrics["estimates"].is_array()) {
      ThrowInputError(metrics_path, "expected fields 'flight' (string) and 'estimates' (array)");
    }
    const std::string flight = metrics["flight"].get<std::string>();
    merged["flights"].push_back({{"flight", flight}, {"directory", dir}});
    // Per-sample errors for the pooled statistics, by file, estimate and column.
    std::map<std::string, std::map<std::string, std::map<std::string, std::vector<double>>>> samples;
    std::set<std::string> missing_files;
    for (const char* file : {"ate.csv", "rde.csv", "rpe.csv"}) {
      const std::string path = Join(dir, file);
      if (!std::filesystem::exists(path)) {
        missing_files.insert(file);
        continue;
      }
      const CsvTable csv = ReadCsv(path);
      csv.RequireColumns({"estimate"});
      for (int row = 0; row < csv.num_rows(); ++row) {
        const std::string& name = csv.GetString(row, "estimate");
        for (const MetricSpec& spec : kMetrics) {
          if (std::string(spec.csv_file) != file || !csv.HasColumn(spec.csv_column)) continue;
          samples[file][name][spec.csv_column].push_back(csv.GetDouble(row, spec.csv_column));
        }
      }
    }
    for (size_t m = 0; m < std::size(kMetrics); ++m) {
      const MetricSpec& spec = kMetrics[m];
      for (const nlohmann::json& estimate : metrics["estimates"]) {
        const std::string context = metrics_path + ": estimate";
        if (!estimate.is_object() || !estimate.contains("name") || !estimate["name"].is_string() ||
            !estimate.contains("metrics") || !estimate["metrics"].is_object()) {
          ThrowInputError(metrics_path, "each estimate needs 'name' and 'metrics'");
        }
        const std::string name = estimate["name"].get<std::string>();
        const auto found = estimate["metrics"].find(spec.key);
        if (found == estimate["metrics"].end()) continue;
        const ErrorStatistics statistics =
            StatisticsFromJson(*found, context + " '" + name + "': metric '" + spec.key + "'");
        const std::vector<double>* per_sample = nullptr;
        if (missing_files.count(spec.csv_file) == 0) {
          const auto& by_name = samples[spec.csv_file];
          const auto it = by_name.find(name);
          static const std::vector<double> kEmpty;
          per_sample = &kEmpty;
          if (it != by_name.end()) {
            const auto column = it->second.find(spec.csv_column);
            if (column != it->second.end()) per_sample = &column->second;
          }
          if (static_cast<int>(per_sample->size()) != statistics.count) {
            LOG(WARNING) << "evaluate --merge: " << Join(dir, spec.csv_file) << " has "
                         << per_sample->size() << " " << spec.csv_column << " samples of '"
                         << name << "' but metrics.json counts " << statistics.count
                         << "; its pooled median is left out";
            per_sample = nullptr;
          }
        }
        tables[m].Add(flight, name, statistics, per_sample);
      }
    }
  }
  CreateDirectories(options.output_dir);
  merged["tables"] = nlohmann::ordered_json::object();
  for (size_t m = 0; m < std::size(kMetrics); ++m) {
    const MetricTable& table = tables[m];
    if (table.methods().empty()) continue;
    WriteTableFiles(options.output_dir, kMetrics[m].key, table);
    nlohmann::ordered_json& t = merged["tables"][kMetrics[m].key];
    t["unit"] = kMetrics[m].unit;
    for (const std::string& method : table.methods()) {
      t[method]["total_mean_of_flights"] = StatisticsToJson(table.Total(method));
      t[method]["pooled"] = StatisticsToJson(table.Pooled(method));
    }
  }
  WriteTables(options.output_dir, tables);
  WriteJsonFile(Join(options.output_dir, "merged.json"), merged);
  LOG(INFO) << "evaluate --merge: " << options.input_dirs.size() << " flight(s) into "
            << options.output_dir;
}

bool RunEvaluationPlots(const std::string& eval_dir, std::string* message) {
  const char* scripts_env = std::getenv("PAVEMAP_SCRIPTS_DIR");
  const std::string script =
      std::string(scripts_env != nullptr ? scripts_env : PAVEMAP_SCRIPTS_DIR) +
      "/plot_evaluation.py";
  if (!std::filesystem::exists(script)) {
    *message = "plot script " + script + " not found (set PAVEMAP_SCRIPTS_DIR)";
    return false;
  }
  std::vector<std::string> candidates;
  if (const char* python = std::getenv("PAVEMAP_PYTHON")) candidates.push_back(python);
  candidates.push_back("python3");
  candidates.push_back("/usr/bin/python3");
  // The script itself is the probe (one Python start instead of two): it exits with
  // kNoMatplotlib when its interpreter lacks matplotlib, the shell with 127 when there is
  // no such interpreter and 126 when it cannot be executed; then the next candidate is tried.
  constexpr int kNoMatplotlib = 3, kCannotExecute = 126, kNotFound = 127;
  const auto unusable = [](int status) {
    return status == kNoMatplotlib || status == kCannotExecute || status == kNotFound;
  };
  const std::string log = Join(eval_dir, "plots.log");
  int status = kNotFound;
  for (const std::string& candidate : candidates) {
    const std::string command = ShellQuote(candidate) + " " + ShellQuote(script) + " " +
                                ShellQuote(eval_dir) + " >/dev/null 2>" + ShellQuote(log);
    const int raw = std::system(command.c_str());
    status = WIFEXITED(raw) ? WEXITSTATUS(raw) : -1;
    if (!unusable(status)) break;
  }
  if (unusable(status)) {
    std::filesystem::remove(log);
    *message = "python3 with matplotlib not found (Debian: apt install python3-matplotlib)";
    return false;
  }
  if (status != 0) {
    *message = "plot script failed, see " + log;
    return false;
  }
  std::filesystem::remove(log);
  *message = "plots written to " + Join(eval_dir, "plots");
  return true;
}

}  // namespace pavemap
