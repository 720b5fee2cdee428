#include <CLI/CLI.hpp>
#include <iostream>
#include <memory>

#include "pipelines/check_flight.h"
#include "pipelines/cli_common.h"
#include "pipelines/pipeline_config.h"

namespace pavemap {

void AddCheckCommand(CLI::App* app) {
  CLI::App* command = app->add_subcommand(
      "check",
      "Validate a flight directory (calibration, frame list, images, GPS) without "
      "reconstructing it; exits 1 naming the first problem the policy rejects");
  auto options = std::make_shared<CheckFlightOptions>();
  auto config_args = std::make_shared<ConfigArgs>();
  auto open_only = std::make_shared<bool>(false);
  command->add_option("flight", options->flight_dir, "Flight directory")->required();
  command->add_flag("--open-only", *open_only,
                    "Only the checks done when a flight is opened; do not decode every frame");
  AddConfigOptions(command, config_args.get());
  command->callback([options, config_args, open_only] {
    const PipelineConfig config =
        LoadPipelineConfig(config_args->config_path, config_args->overrides);
    options->input = config.input;
    options->gps_time_offset_s = config.evaluation.time_offset_s;
    options->all_frames = !*open_only;
    std::cout << FormatCheckFlightSummary(RunCheckFlight(*options));
  });
}

}  // namespace pavemap
