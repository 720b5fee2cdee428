#include "pipelines/cli_common.h"

#include <CLI/CLI.hpp>
#include <memory>

#include "io/flight_reader.h"
#include "pavemap/version.h"
#include "pipelines/pipeline_config.h"

namespace pavemap {

void AddConfigOptions(CLI::App* command, ConfigArgs* args) {
  command->add_option("--config", args->config_path,
                      "JSON file of options (see configs/default.json); unknown keys are errors")
      ->check(CLI::ExistingFile);
  // Collected through each() rather than bound to the vector, so that --layout below can add
  // to the same list: CLI11 runs option callbacks in the order the options were added.
  command
      ->add_option("--set", "Override one option, e.g. --set vo.normal_weight=0 (repeatable)")
      ->type_name("SECTION.KEY=VALUE ...")
      ->take_all()
      ->each([args](const std::string& assignment) { args->overrides.push_back(assignment); });
  command
      ->add_option("--layout",
                   "Flight layout: auto, pavemap, kitti or euroc (same as --set input.layout=...)")
      ->type_name("LAYOUT")
      ->default_str(ToString(FlightReaderOptions{}.layout))
      ->check(CLI::IsMember({"auto", "pavemap", "kitti", "euroc"}))
      ->each([args](const std::string& layout) {
        args->overrides.push_back("input.layout=" + layout);
      });
  command->footer("Options settable with --config/--set (defaults):\n" + DescribePipelineConfig());
}

std::string VersionString() {
  return std::string("pavemap ") + PAVEMAP_VERSION + " (git " + PAVEMAP_GIT_REVISION + ")";
}

}  // namespace pavemap
