#pragma once

// `pavemap batch`: every flight under a root directory through `pavemap reconstruct`, locally
// (child processes, up to --jobs at a time) or on a Slurm cluster (one job array plus a merge
// job). The unit of work is one child `pavemap reconstruct FLIGHT -o OUT/<flight>[/lambda0]`,
// so a crash of one flight cannot take the batch down and the same unit runs unchanged on a
// scheduler. A unit is finished when its report.json (written last, atomically, by
// reconstruct) says "ok" for the same configuration and the same input fingerprint; finished
// units are skipped on a rerun. Per-unit results are merged into OUT/summary.{md,csv,tex} and
// OUT/batch_report.json by a separate step (the merge), which is what a Slurm merge job runs.
//
// Files the batch keeps in OUT/.pavemap/:
//   config_<method>.json         the configuration every unit of that method runs with
//   plan.json                    every unit of the batch (name, method, flight, output dir)
//   slurm/list-<n>.json          one Slurm submission: array task index -> unit (written once)
//   slurm/array-<n>.sbatch, merge-<n>.sbatch, %A_%a.out   submission scripts and scheduler logs

#include <string>
#include <vector>

#include "pipelines/pipeline_config.h"

namespace pavemap {

enum class BatchExecutor {
  kLocal,  // child processes on this machine
  kSlurm,  // sbatch: one array task per unfinished unit, then a merge job (afterany)
};
const char* ToString(BatchExecutor executor);
BatchExecutor ParseBatchExecutor(const std::string& name, const std::string& context);

struct SlurmOptions {
  // Partition (sbatch --partition); empty: the cluster's default.
  std::string partition;
  // Time limit of each flight task (sbatch --time), e.g. "02:00:00"; empty: the default.
  std::string time_limit;
  // CPUs of each flight task (sbatch --cpus-per-task); the flight runs that many threads.
  int cpus_per_flight = 2;
  // Memory of each flight task (sbatch --mem), e.g. "4G"; empty: the default.
  std::string mem;
  // Block until the merge job has ended and return its status.
  bool wait = false;
  // How often --wait asks the scheduler about the merge job.
  double poll_interval_s = 2.0;
  // Directory of the Slurm client commands (sbatch, scontrol); empty: found on PATH.
  std::string bin_dir;

  void Check() const;
};

struct BatchOptions {
  // Directory searched (recursively) for flight directories of any supported layout.
  std::string root_dir;
  // Output root: OUT/<flight>/ per flight, summaries and batch_report.json at the top.
  std::string output_dir;
  // Flights processed at the same time (local executor).
  int jobs = 1;
  // Threads inside each flight; 0: the machine's cores divided by `jobs` (at least 1).
  int threads_per_flight = 0;
  // Also run every flight with the normal constraint off (λ = 0) as the ablation baseline,
  // into OUT/<flight>/lambda0/; the summary gets one column group per method.
  bool ablation = false;
  // Redo every unit, finished or not (and every stage inside it).
  bool force = false;
  // Configuration of the main method ("ours"); the baseline is this with λ = 0.
  PipelineConfig config;
  BatchExecutor executor = BatchExecutor::kLocal;
  SlurmOptions slurm;
  // The pavemap executable the units run (an absolute path when the executor is Slurm).
  std::string pavemap_binary;

  void Check() const;
};

// A flight found under the root: `name` is its path relative to the root ("." → its
// directory name), used as its output directory name.
struct BatchFlight {
  std::string name;
  std::string flight_dir;
};
// Every directory under `root_dir` whose layout DetectFlightLayout recognises, in sorted order.
// The search does not descend into a flight, into hidden directories, or into `exclude_dir`
// (the batch's own output directory when it lies under the root).
std::vector<BatchFlight> DiscoverFlights(const std::string& root_dir,
                                         const std::string& exclude_dir = "");

// What the batch ended with.
struct BatchResult {
  int num_units = 0;
  int num_ok = 0;       // finished, including the ones reused from an earlier run
  int num_reused = 0;   // finished before this run and skipped
  int num_failed = 0;
  int num_submitted = 0;   // Slurm: array tasks submitted
  std::string array_job_id;  // Slurm
  std::string merge_job_id;  // Slurm
  // Slurm without --wait: 0 once submitted. Otherwise 0 when every unit finished, else 1.
  int exit_code = 0;
};

BatchResult RunBatch(const BatchOptions& options);

// The merge step: reads OUT/.pavemap/plan.json, each unit's report.json and the exit status a
// run of this plan recorded for it (OUT/<unit>/.pavemap/run_status.json: exit code, wall
// time, log, Slurm job/task), writes OUT/summary.{md,csv,tex} over the finished units and
// OUT/batch_report.json. Both executors end with it; exit_code is 1 when a unit failed.
BatchResult RunBatchMerge(const std::string& output_dir);

// One Slurm array task: runs unit `index` of the submission list as a child reconstruct with
// its output in OUT/<unit>/slurm-<job>_<task>.log, records the exit status for the merge job,
// and returns the child's exit code.
int RunBatchTask(const std::string& list_path, int index);

}  // namespace pavemap
