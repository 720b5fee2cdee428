// `pavemap ba OUT`: the full normal-constrained bundle adjustment as a stage of its own.
// Reads OUT/map.bin (the VO's sparse map), writes OUT/map_ba.bin, keyframes.tum,
// trajectory.tum (plus the VO-only keyframes_vo.tum / trajectory_vo.tum) and ba_report.json.
// Thin layer over RunBa in src/ba/run_ba.h; options come from the "ba" config section.

#include <CLI/CLI.hpp>
#include <memory>

#include "ba/run_ba.h"
#include "pipelines/cli_common.h"
#include "pipelines/pipeline_config.h"

namespace pavemap {

void AddBaCommand(CLI::App* app) {
  CLI::App* command = app->add_subcommand(
      "ba", "Full normal-constrained bundle adjustment of a VO output directory");
  auto options = std::make_shared<BaRunOptions>();
  auto config_args = std::make_shared<ConfigArgs>();
  auto threads = std::make_shared<int>(-1);
  command->add_option("directory", options->directory,
                      "Stage directory holding the VO's map.bin; the results are written there")
      ->required();
  command->add_option("--map", options->input_map,
                      "Input sparse map instead of DIRECTORY/map.bin")
      ->check(CLI::ExistingFile);
  command->add_option("--threads", *threads,
                      "Threads (same as --set ba.num_threads=N); 0 = all cores, results do "
                      "not depend on it");
  AddConfigOptions(command, config_args.get());
  command->callback([options, config_args, threads] {
    const PipelineConfig config =
        LoadPipelineConfig(config_args->config_path, config_args->overrides);
    options->ba = config.ba;
    if (*threads >= 0) options->ba.num_threads = *threads;
    RunBa(*options);
  });
}

}  // namespace pavemap
