#pragma once

// Shared pieces of the subcommands' thin CLI layer. CLI11 is included only by the command
// files in pipelines/, never by a library header.

#include <string>
#include <vector>

namespace CLI {
class App;
}

namespace pavemap {

// --config FILE.json and repeatable --set section.key=value.
struct ConfigArgs {
  std::string config_path;
  std::vector<std::string> overrides;
};
// Adds the two options and a footer that lists every config key with its default.
void AddConfigOptions(CLI::App* command, ConfigArgs* args);

// Each subcommand lives in its own pipelines/command_*.cc and is added to the app here.
void AddReconstructCommand(CLI::App* app);
// `pavemap ba OUT`: the full normal-constrained BA of a VO output directory.
void AddBaCommand(CLI::App* app);
// `pavemap batch` (local or Slurm) and its internal halves `batch-task`, `batch-merge`.
void AddBatchCommand(CLI::App* app);
// `pavemap synth`: renders synthetic stereo flights with ground truth (src/synth).
void AddSynthCommand(CLI::App* app);

}  // namespace pavemap
