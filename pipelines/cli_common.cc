#include "pipelines/cli_common.h"

#include <CLI/CLI.hpp>

#include "pipelines/pipeline_config.h"

namespace pavemap {

void AddConfigOptions(CLI::App* command, ConfigArgs* args) {
  command->add_option("--config", args->config_path,
                      "JSON file of options (see configs/default.json); unknown keys are errors")
      ->check(CLI::ExistingFile);
  command->add_option("--set", args->overrides,
                      "Override one option, e.g. --set vo.normal_weight=0 (repeatable)");
  command->footer("Options settable with --config/--set (defaults):\n" + DescribePipelineConfig());
}

}  // namespace pavemap
