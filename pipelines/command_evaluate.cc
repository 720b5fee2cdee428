// `pavemap evaluate`: thin CLI over eval's RunEvaluate / RunMergeEvaluations.
//
//   pavemap evaluate --reference FLIGHT/gps.csv --estimate ours=OUT/trajectory.tum
//                    --estimate orbslam2=orb.tum -o OUT/eval
//   pavemap evaluate --flight FLIGHT --estimate ours=OUT/trajectory.tum -o OUT/eval
//   pavemap evaluate --merge runs/*/eval -o tables/

#include <CLI/CLI.hpp>
#include <filesystem>
#include <glog/logging.h>
#include <memory>
#include <nlohmann/json.hpp>
#include <sstream>

#include "core/error.h"
#include "eval/evaluate.h"
#include "io/calibration.h"
#include "io/json_file.h"
#include "pipelines/cli_common.h"
#include "pipelines/pipeline_config.h"

namespace pavemap {
namespace {

struct EvaluateArgs {
  std::vector<std::string> estimates;        // NAME=FILE
  std::vector<std::string> estimate_times;   // NAME=FILE
  std::string flight_dir;
  std::string config_path;
  std::vector<std::string> overrides;
  std::string alignment, rde_delta_unit, rpe_delta_unit, rpe_pairs_from, gps_policy;
  std::vector<double> lever_arm;
  std::vector<double> enu_origin;
  bool no_plots = false;
  std::vector<std::string> merge_dirs;
};

std::pair<std::string, std::string> SplitAssignment(const std::string& text, const char* option) {
  const size_t equals = text.find('=');
  if (equals == std::string::npos || equals == 0 || equals + 1 == text.size()) {
    throw InputError(std::string(option) + " '" + text + "': expected NAME=FILE");
  }
  return {text.substr(0, equals), text.substr(equals + 1)};
}

void ResolveFlightDefaults(const std::string& flight_dir, EvaluateOptions* options,
                           bool lever_arm_given) {
  namespace fs = std::filesystem;
  if (!fs::is_directory(flight_dir)) ThrowInputError(flight_dir, "flight directory not found");
  if (options->reference_path.empty()) {
    const fs::path gps = fs::path(flight_dir) / "gps.csv";
    const fs::path poses = fs::path(flight_dir) / "groundtruth" / "poses.tum";
    if (fs::exists(gps)) {
      options->reference_path = gps.string();
    } else if (fs::exists(poses)) {
      options->reference_path = poses.string();
    } else {
      ThrowInputError(flight_dir, "has neither gps.csv nor groundtruth/poses.tum to evaluate "
                                  "against (give --reference)");
    }
  }
  const fs::path calibration = fs::path(flight_dir) / "calibration.json";
  if (!lever_arm_given && fs::exists(calibration) &&
      options->reference_path.size() >= 7 &&
      options->reference_path.compare(options->reference_path.size() - 7, 7, "gps.csv") == 0) {
    // The GPS antenna offset of this flight's rig, applied before alignment.
    options->eval.lever_arm_m = ReadCalibrationJson(calibration.string()).rig.gps_lever_arm_m;
  }
  // A synthetic flight's ENU origin (groundtruth/origin.json) puts GPS, ground truth and
  // trajectory_enu.tum in one frame; real flights use the first fix.
  const fs::path origin = fs::path(flight_dir) / "groundtruth" / "origin.json";
  if (options->eval.enu_origin.empty() && fs::exists(origin)) {
    const nlohmann::json j = ReadJsonFile(origin.string());
    for (const char* key : {"latitude_deg", "longitude_deg", "altitude_m"}) {
      if (!j.is_object() || !j.contains(key) || !j[key].is_number()) {
        ThrowInputError(origin.string(), std::string("expected a number field '") + key + "'");
      }
      options->eval.enu_origin.push_back(j[key].get<double>());
    }
  }
  if (options->flight_name.empty()) {
    options->flight_name = fs::absolute(fs::path(flight_dir)).lexically_normal().filename().string();
    if (options->flight_name.empty()) {
      options->flight_name =
          fs::absolute(fs::path(flight_dir)).lexically_normal().parent_path().filename().string();
    }
  }
}

}  // namespace

void AddEvaluateCommand(CLI::App* app) {
  CLI::App* command = app->add_subcommand(
      "evaluate",
      "Score trajectories against GPS or ground truth (ATE, RDE, RPE; paper-layout tables), "
      "or --merge many flights' metrics.json into one table");
  auto options = std::make_shared<EvaluateOptions>();
  auto args = std::make_shared<EvaluateArgs>();
  command->add_option("--estimate", args->estimates,
                      "NAME=FILE: an estimate to score, TUM or KITTI poses (repeatable; NAME is "
                      "its column group in the tables)")
      ->type_name("NAME=FILE");
  command->add_option("--estimate-times", args->estimate_times,
                      "NAME=FILE: timestamps (one per line) of a KITTI-format estimate")
      ->type_name("NAME=FILE");
  command->add_option("--reference", options->reference_path,
                      "gps.csv (converted to ENU), or ground-truth poses (TUM, or KITTI with "
                      "--reference-times)");
  command->add_option("--reference-times", options->reference_timestamps_path,
                      "Timestamps file of a KITTI-format reference");
  command->add_option("--flight", args->flight_dir,
                      "Flight directory: reference defaults to its gps.csv (else "
                      "groundtruth/poses.tum), lever arm to its calibration.json, ENU origin to "
                      "its groundtruth/origin.json");
  command->add_option("-o,--output", options->output_dir, "Output directory")->required();
  command->add_option("--name", options->flight_name,
                      "Row label of this flight in the tables (default: the flight directory)");
  command->add_option("--config", args->config_path,
                      "Pipeline config JSON (e.g. a run's config_used.json); its 'evaluation' "
                      "section gives the defaults of the options below")
      ->check(CLI::ExistingFile);
  command->add_option("--set", args->overrides,
                      "Override a config option, e.g. --set evaluation.max_gap_s=0.5")
      ->type_name("SECTION.KEY=VALUE");
  command->add_option("--alignment", args->alignment, "se3 (default), sim3 or none")
      ->check(CLI::IsMember({"se3", "sim3", "none"}));
  auto* align_first = command->add_option("--align-first-s", options->eval.align_first_s,
                                          "Align on the first N seconds only (0 = all)");
  auto* max_gap = command->add_option(
      "--max-gap-s", options->eval.max_gap_s,
      "Longest estimate gap (s) interpolated across; longer gaps drop the samples inside");
  auto* offset = command->add_option("--time-offset-s", options->eval.time_offset_s,
                                     "Added to estimate times (estimate + offset = reference)");
  auto* rde_delta = command->add_option("--rde-delta", options->eval.rde_delta, "RDE interval");
  command->add_option("--rde-delta-unit", args->rde_delta_unit, "samples (default), m or s")
      ->check(CLI::IsMember({"samples", "m", "s"}));
  auto* rpe_delta = command->add_option("--rpe-delta", options->eval.rpe_delta, "RPE interval");
  command->add_option("--rpe-delta-unit", args->rpe_delta_unit, "samples, m (default) or s")
      ->check(CLI::IsMember({"samples", "m", "s"}));
  command->add_option("--rpe-pairs-from", args->rpe_pairs_from,
                      "Whose path picks RPE pairs in metres: estimate (evo default) or reference")
      ->check(CLI::IsMember({"estimate", "reference"}));
  command->add_option("--lever-arm", args->lever_arm,
                      "GPS antenna in the left-camera frame, metres: X,Y,Z")
      ->delimiter(',')
      ->expected(3);
  command->add_option("--enu-origin", args->enu_origin,
                      "ENU origin LAT,LON,ALT for gps.csv (default: first fix)")
      ->delimiter(',')
      ->expected(3);
  command->add_option("--gps-policy", args->gps_policy,
                      "Bad gps.csv rows: strict (fail, default) or skip (drop with a warning)")
      ->check(CLI::IsMember({"strict", "skip"}));
  command->add_flag("--no-plots", args->no_plots, "Do not call scripts/plot_evaluation.py");
  command->add_option("--merge", args->merge_dirs,
                      "Merge mode: directories holding metrics.json, one per flight")
      ->type_name("DIR...");

  command->callback([options, args, align_first, max_gap, offset, rde_delta, rpe_delta] {
    if (!args->merge_dirs.empty()) {
      if (!args->estimates.empty() || !options->reference_path.empty()) {
        throw InputError("evaluate: --merge takes metrics.json directories only, not "
                         "--estimate/--reference");
      }
      MergeOptions merge;
      merge.input_dirs = args->merge_dirs;
      merge.output_dir = options->output_dir;
      RunMergeEvaluations(merge);
      return;
    }
    // Config first, then the explicit flags on top. CLI11 already wrote the numeric flags
    // into options->eval; keep those values and take the rest from the config.
    const EvalOptions flags = options->eval;
    if (!args->config_path.empty() || !args->overrides.empty()) {
      options->eval = LoadPipelineConfig(args->config_path, args->overrides).evaluation;
    }
    if (align_first->count() > 0) options->eval.align_first_s = flags.align_first_s;
    if (max_gap->count() > 0) options->eval.max_gap_s = flags.max_gap_s;
    if (offset->count() > 0) options->eval.time_offset_s = flags.time_offset_s;
    if (rde_delta->count() > 0) options->eval.rde_delta = flags.rde_delta;
    if (rpe_delta->count() > 0) options->eval.rpe_delta = flags.rpe_delta;
    const std::string context = "evaluate: command line";
    if (!args->alignment.empty()) {
      options->eval.alignment = ParseAlignmentType(args->alignment, context);
    }
    if (!args->rde_delta_unit.empty()) {
      options->eval.rde_delta_unit = ParseDeltaUnit(args->rde_delta_unit, context);
    }
    if (!args->rpe_delta_unit.empty()) {
      options->eval.rpe_delta_unit = ParseDeltaUnit(args->rpe_delta_unit, context);
    }
    if (!args->rpe_pairs_from.empty()) {
      options->eval.rpe_pairs_from = ParsePairsFrom(args->rpe_pairs_from, context);
    }
    if (!args->lever_arm.empty()) {
      options->eval.lever_arm_m =
          Eigen::Vector3d(args->lever_arm[0], args->lever_arm[1], args->lever_arm[2]);
    }
    if (!args->enu_origin.empty()) options->eval.enu_origin = args->enu_origin;
    if (!args->gps_policy.empty()) {
      options->gps_policy = ParseBadInputPolicy(args->gps_policy, context);
    }
    options->plots = !args->no_plots;
    if (!args->flight_dir.empty()) {
      ResolveFlightDefaults(args->flight_dir, options.get(), !args->lever_arm.empty());
    }
    options->estimates.clear();
    for (const std::string& text : args->estimates) {
      const auto [name, path] = SplitAssignment(text, "--estimate");
      options->estimates.push_back({name, path, ""});
    }
    for (const std::string& text : args->estimate_times) {
      const auto [name, path] = SplitAssignment(text, "--estimate-times");
      bool found = false;
      for (EstimateInput& input : options->estimates) {
        if (input.name == name) {
          input.timestamps_path = path;
          found = true;
        }
      }
      if (!found) {
        throw InputError("--estimate-times " + text + ": no --estimate named '" + name + "'");
      }
    }
    const FlightEvaluation evaluation = RunEvaluate(*options);
    // The reference's skipped rows and gaps, also in metrics.json: said where they are seen.
    for (const InputWarning& warning : evaluation.warnings) {
      LOG(WARNING) << ToString(warning);
    }
  });
}

}  // namespace pavemap
