#include <CLI/CLI.hpp>
#include <memory>

#include "pipelines/cli_common.h"
#include "synth/synth.h"

namespace pavemap {

void AddSynthCommand(CLI::App* app) {
  CLI::App* command = app->add_subcommand(
      "synth", "Render a synthetic stereo flight over a road, with ground truth (docs/synth.md)");
  auto options = std::make_shared<SynthOptions>();
  auto preset = std::make_shared<std::string>("demo");
  command->add_option("-o,--output", options->output_dir,
                      "Flight directory (demo), or root of one directory per flight (benchmark)")
      ->required();
  command->add_option("--preset", *preset, "demo (one 20 s flight) or benchmark (flight set)")
      ->capture_default_str();
  command->add_option("--seed", options->seed,
                      "Seed (benchmark: added to each flight's own seed); default: the preset's");
  command->add_option("--duration-s", options->duration_s,
                      "Flight duration in seconds; default: the preset's");
  command->add_option("--texture-dir", options->texture_dir,
                      "Photo textures: DIR/asphalt/*.jpg, DIR/shoulder/{grass,gravel,brick}.png "
                      "(e.g. ../shared/data/textures); default: procedural")
      ->check(CLI::ExistingDirectory);
  command->add_option("--config", options->config_path,
                      "JSON of flight options applied to every flight (see docs/synth.md)")
      ->check(CLI::ExistingFile);
  command->add_option("--max-frames", options->max_frames, "Stop after N frames (quick runs)");
  command->callback([options, preset] {
    options->preset = ParseSynthPreset(*preset, "--preset");
    RunSynth(*options);
  });
}

}  // namespace pavemap
