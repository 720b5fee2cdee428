#include <CLI/CLI.hpp>
#include <memory>

#include "pipelines/cli_common.h"
#include "pipelines/reconstruct.h"
#include "pipelines/stage_cache.h"

namespace pavemap {

void AddReconstructCommand(CLI::App* app) {
  CLI::App* command = app->add_subcommand(
      "reconstruct", "Reconstruct one flight: disparity, VO, full BA, map, evaluation");
  auto options = std::make_shared<ReconstructOptions>();
  auto config_args = std::make_shared<ConfigArgs>();
  auto from = std::make_shared<std::string>();
  command->add_option("flight", options->flight_dir, "Flight directory")->required();
  command->add_option("-o,--output", options->output_dir, "Output directory (required)");
  command->add_option("--method", options->method,
                      "Label of this run in the evaluation tables (the batch's ablation: lambda0)");
  command->add_option("--name", options->flight_name,
                      "Row label in the evaluation tables (default: the flight directory's name)");
  command->add_option("--threads", options->num_threads,
                      "Threads inside the flight; 0 = all cores (results do not depend on it)");
  command->add_flag("--force", options->cache.force,
                    "Redo every stage, even the ones whose cached outputs are up to date");
  command->add_option("--from", *from,
                      "Redo this stage and the ones after it: vo, ba, eval, map, plots");
  AddConfigOptions(command, config_args.get());
  command->callback([options, config_args, from] {
    options->config = LoadPipelineConfig(config_args->config_path, config_args->overrides);
    if (!from->empty()) {
      options->cache.has_from = true;
      options->cache.from = ParseStage(*from, "--from");
    }
    RunReconstruct(*options);
  });
}

}  // namespace pavemap
