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
  // In command-line order; `--layout X` is appended as "input.layout=X" after every --set.
  std::vector<std::string> overrides;
};
// Adds --config, --set and --layout (shorthand for --set input.layout=...) and a footer that
// lists every config key with its default. Pass args->config_path and args->overrides to
// LoadPipelineConfig.
void AddConfigOptions(CLI::App* command, ConfigArgs* args);

// "pavemap 0.1.0 (git 0123abcd4567)": the version and the git revision that was built.
std::string VersionString();

// Each subcommand lives in its own pipelines/command_*.cc and is added to the app here.
void AddReconstructCommand(CLI::App* app);
// `pavemap disparity FLIGHT -o OUT`: the stereo stage alone (src/stereo/disparity_run.h).
void AddDisparityCommand(CLI::App* app);
// `pavemap vo FLIGHT -o OUT`: the stereo VO alone (src/vo/run_vo.h).
void AddVoCommand(CLI::App* app);
// `pavemap ba OUT`: the full normal-constrained BA of a VO output directory.
void AddBaCommand(CLI::App* app);
// `pavemap batch` (local or Slurm) and its internal halves `batch-task`, `batch-merge`.
void AddBatchCommand(CLI::App* app);
// `pavemap config`: prints the effective configuration (defaults, --config, --set) as JSON;
// `pavemap config --dump-defaults -o configs/default.json` regenerates the defaults file.
void AddConfigCommand(CLI::App* app);
// `pavemap check FLIGHT`: opens and validates a flight without reconstructing it.
void AddCheckCommand(CLI::App* app);
// `pavemap evaluate`: ATE/RDE/RPE against GPS or ground truth, tables, plots, --merge.
void AddEvaluateCommand(CLI::App* app);
// `pavemap synth`: renders synthetic stereo flights with ground truth (src/synth).
void AddSynthCommand(CLI::App* app);
// `pavemap fuse OUT`: dense map of a reconstruction (pipelines/fuse_stage.h).
void AddFuseCommand(CLI::App* app);

}  // namespace pavemap
