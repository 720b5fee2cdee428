#include <CLI/CLI.hpp>
#include <filesystem>
#include <memory>
#include <stdexcept>

#include "pipelines/batch.h"
#include "pipelines/cli_common.h"

namespace pavemap {
namespace {

// The running executable, so that child units and Slurm tasks run exactly this build.
std::string SelfExecutable() {
  std::error_code error;
  const std::filesystem::path self = std::filesystem::read_symlink("/proc/self/exe", error);
  if (error) throw std::runtime_error("batch: cannot resolve /proc/self/exe: " + error.message());
  return self.string();
}


}  // namespace

void AddBatchCommand(CLI::App* app) {
  CLI::App* command = app->add_subcommand(
      "batch",
      "Reconstruct every flight under ROOT into OUT/<flight>/, resumable, locally or on Slurm; "
      "then OUT/summary.{md,csv,tex} and OUT/batch_report.json");
  auto options = std::make_shared<BatchOptions>();
  auto config_args = std::make_shared<ConfigArgs>();
  auto executor = std::make_shared<std::string>("local");
  command->add_option("root", options->root_dir, "Directory searched for flights")->required();
  command->add_option("-o,--output", options->output_dir, "Output directory")->required();
  command->add_option("-j,--jobs", options->jobs, "Flights run at the same time (local)");
  command->add_option("--threads", options->threads_per_flight,
                      "Threads inside each flight; 0 = cores / jobs");
  command->add_flag("--ablation", options->ablation,
                    "Also run every flight with lambda = 0 (into OUT/<flight>/lambda0/)");
  command->add_flag("--force", options->force, "Redo finished flights and every stage");
  command->add_option("--executor", *executor, "Where the flights run: local or slurm")
      ->check(CLI::IsMember({"local", "slurm"}));
  command->add_option("--partition", options->slurm.partition, "Slurm partition");
  command->add_option("--time", options->slurm.time_limit,
                      "Slurm time limit per flight task, e.g. 02:00:00");
  command->add_option("--cpus-per-flight", options->slurm.cpus_per_flight,
                      "Slurm CPUs per flight task (its thread count)");
  command->add_option("--mem", options->slurm.mem, "Slurm memory per flight task, e.g. 4G");
  command->add_flag("--wait", options->slurm.wait,
                    "Slurm: block until the merge job ends and return its status");
  AddConfigOptions(command, config_args.get());
  command->callback([options, config_args, executor] {
    options->config = LoadPipelineConfig(config_args->config_path, config_args->overrides);
    options->executor = ParseBatchExecutor(*executor, "--executor");
    options->pavemap_binary = SelfExecutable();
    const BatchResult result = RunBatch(*options);
    // CLI::RuntimeError carries an exit code through main without a message of its own: the
    // failures were reported above and in batch_report.json.
    if (result.exit_code != 0) throw CLI::RuntimeError(result.exit_code);
  });

  // The two halves a Slurm submission runs; not meant to be typed.
  CLI::App* task = app->add_subcommand("batch-task", "(internal) one Slurm array task of a batch");
  task->group("");
  auto list_path = std::make_shared<std::string>();
  auto index = std::make_shared<int>(0);
  task->add_option("list", *list_path, "Submission list written by batch")->required();
  task->add_option("index", *index, "Array task index")->required();
  task->callback([list_path, index] {
    const int code = RunBatchTask(*list_path, *index);
    if (code != 0) throw CLI::RuntimeError(code);
  });

  CLI::App* merge = app->add_subcommand("batch-merge", "(internal) the merge step of a batch");
  merge->group("");
  auto merge_dir = std::make_shared<std::string>();
  merge->add_option("output", *merge_dir, "Batch output directory")->required();
  merge->callback([merge_dir] {
    const BatchResult result = RunBatchMerge(*merge_dir);
    if (result.exit_code != 0) throw CLI::RuntimeError(result.exit_code);
  });
}

}  // namespace pavemap
