#pragma once

// `pavemap evaluate`: score one or more estimates of one flight against its reference and
// write metrics.json, per-sample CSVs, paper-layout tables and plots; or merge many flights'
// metrics.json into one table. Layout of the output: docs/evaluation.md.

#include <string>
#include <vector>

#include "core/error.h"
#include "eval/eval_options.h"
#include "eval/reference.h"
#include "eval/trajectory_metrics.h"

namespace pavemap {

// One estimate: its table name and file (TUM, or KITTI with a timestamps file).
struct EstimateInput {
  std::string name;
  std::string path;
  std::string timestamps_path;  // KITTI only
};

struct EvaluateOptions {
  // At least one; names must be unique (they are the tables' column groups).
  std::vector<EstimateInput> estimates;
  // gps.csv, or ground-truth poses (TUM, or KITTI with reference_timestamps_path).
  std::string reference_path;
  std::string reference_timestamps_path;
  // Where metrics.json, the CSVs, tables and plots go (created).
  std::string output_dir;
  // Row label of the tables; empty = the flight directory's name (the reference's parent, or
  // its grandparent for groundtruth/poses.tum).
  std::string flight_name;
  EvalOptions eval;
  // Bad gps.csv rows: fail (strict) or drop with a warning (skip).
  BadInputPolicy gps_policy = BadInputPolicy::kStrict;
  // Call scripts/plot_evaluation.py when python3 with matplotlib is available.
  bool plots = true;

  // std::invalid_argument naming the field.
  void Check() const;
};

struct FlightEvaluation {
  std::string flight_name;
  ReferenceTrajectory reference;
  EvalOptions options;
  std::vector<EstimateEvaluation> estimates;
  std::vector<InputWarning> warnings;
};

// Loads everything, evaluates each estimate, writes the outputs. Throws InputError for bad
// input; outputs are written atomically, file by file.
FlightEvaluation RunEvaluate(const EvaluateOptions& options);

// For in-process callers (the pipeline): writes metrics.json, ate.csv, rde.csv, rpe.csv and
// the tables of an evaluation already computed, then the plots when `plots`.
void WriteFlightEvaluation(const std::string& output_dir, const FlightEvaluation& evaluation,
                           bool plots);

// The flight directory's name for a reference path (see EvaluateOptions::flight_name).
std::string FlightNameFromReference(const std::string& reference_path);

struct MergeOptions {
  // Directories holding a metrics.json written by RunEvaluate/WriteFlightEvaluation.
  std::vector<std::string> input_dirs;
  std::string output_dir;
};

// One table per metric over all flights (rows) and methods (column groups), with Total =
// mean of per-flight statistics and Pooled = all samples (from the per-sample CSVs beside
// each metrics.json; when one is missing, the pooled median is left out). Writes
// tables.md, table_<metric>.{md,csv,tex} and merged.json into output_dir.
void RunMergeEvaluations(const MergeOptions& options);

// Runs scripts/plot_evaluation.py on an evaluation directory (PNG + PDF into DIR/plots).
// Returns false with the reason in *message when python3 + matplotlib or the script are not
// available or the script failed; never throws for that.
bool RunEvaluationPlots(const std::string& eval_dir, std::string* message);

}  // namespace pavemap
