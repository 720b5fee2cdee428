#include <CLI/CLI.hpp>
#include <memory>

#include "pipelines/cli_common.h"
#include "pipelines/reconstruct.h"

namespace pavemap {

void AddReconstructCommand(CLI::App* app) {
  CLI::App* command = app->add_subcommand(
      "reconstruct", "Reconstruct one flight: disparity, VO, full BA, map, evaluation");
  auto options = std::make_shared<ReconstructOptions>();
  auto config_args = std::make_shared<ConfigArgs>();
  command->add_option("flight", options->flight_dir, "Flight directory")->required();
  command->add_option("-o,--output", options->output_dir, "Output directory")->required();
  AddConfigOptions(command, config_args.get());
  command->callback([options, config_args] {
    options->config = LoadPipelineConfig(config_args->config_path, config_args->overrides);
    RunReconstruct(*options);
  });
}

}  // namespace pavemap
