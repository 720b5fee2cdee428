#include <CLI/CLI.hpp>
#include <iostream>
#include <memory>

#include "pipelines/cli_common.h"
#include "pipelines/pipeline_config.h"
#include "stereo/disparity_run.h"

namespace pavemap {

void AddDisparityCommand(CLI::App* app) {
  CLI::App* command = app->add_subcommand(
      "disparity",
      "Stereo stage alone: disparity PNGs (x256), normal maps (.npy + colour PNG) and the "
      "per-frame ground planes (planes.csv)");
  auto options = std::make_shared<DisparityOptions>();
  auto config_args = std::make_shared<ConfigArgs>();
  auto planes_only = std::make_shared<bool>(false);
  command->add_option("flight", options->flight_dir, "Flight directory")->required();
  command->add_option("-o,--output", options->output_dir, "Output directory")->required();
  command->add_option("--frame-step", options->frame_step, "Process every n-th frame")
      ->check(CLI::PositiveNumber);
  command->add_option("--max-frames", options->max_frames, "Stop after this many frames (0 = all)")
      ->check(CLI::NonNegativeNumber);
  command->add_flag("--planes-only", *planes_only,
                    "Write planes.csv only (no dense maps; the fast per-frame path)");
  AddConfigOptions(command, config_args.get());
  command->callback([options, config_args, planes_only] {
    const PipelineConfig config =
        LoadPipelineConfig(config_args->config_path, config_args->overrides);
    options->input = config.input;
    options->stereo = config.stereo;
    options->write_maps = !*planes_only;
    const DisparitySummary summary = RunDisparity(*options);
    std::cout << "disparity: " << summary.frames_processed << " frames, " << summary.valid_planes
              << " valid ground planes, " << summary.failed_frames << " failed, "
              << summary.warnings.size() << " warnings; output in " << options->output_dir
              << "\n";
  });
}

}  // namespace pavemap
