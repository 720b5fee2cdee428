#include <CLI/CLI.hpp>
#include <iostream>
#include <memory>

#include "core/error.h"
#include "io/atomic_write.h"
#include "pipelines/cli_common.h"
#include "pipelines/pipeline_config.h"

namespace pavemap {

void AddConfigCommand(CLI::App* app) {
  CLI::App* command = app->add_subcommand(
      "config",
      "Print the effective configuration as JSON (defaults, then --config, then --set); "
      "'pavemap config --dump-defaults -o configs/default.json' regenerates the defaults file");
  auto config_args = std::make_shared<ConfigArgs>();
  auto output = std::make_shared<std::string>();
  auto dump_defaults = std::make_shared<bool>(false);
  command->add_flag("--dump-defaults", *dump_defaults,
                    "Print the built-in defaults only (what configs/default.json must hold)");
  command->add_option("-o,--output", *output, "Write the JSON to this file (atomic) instead of stdout");
  AddConfigOptions(command, config_args.get());
  command->callback([config_args, output, dump_defaults] {
    if (*dump_defaults && (!config_args->config_path.empty() || !config_args->overrides.empty())) {
      throw InputError("config: --dump-defaults cannot be combined with --config/--set/--layout");
    }
    const PipelineConfig config =
        *dump_defaults ? PipelineConfig{}
                       : LoadPipelineConfig(config_args->config_path, config_args->overrides);
    const std::string text = PipelineConfigToText(config);
    if (output->empty()) {
      std::cout << text;
    } else {
      WriteFileAtomically(*output, text);
    }
  });
}

}  // namespace pavemap
