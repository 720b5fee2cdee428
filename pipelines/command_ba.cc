// `pavemap ba OUT`: the full normal-constrained bundle adjustment as a stage of its own.
// Reads OUT/map.bin (the VO's sparse map), writes OUT/map_ba.bin, keyframes.tum,
// trajectory.tum (plus the VO-only keyframes_vo.tum / trajectory_vo.tum) and ba_report.json.
// Thin layer over RunBa in src/ba/run_ba.h; options come from the "ba" config section. When
// the BA uses the normal factor, the frames whose ground the VO left unmeasured are measured
// from the flight's images (--flight, or the flight of DIRECTORY/vo_report.json).

#include <CLI/CLI.hpp>
#include <filesystem>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>

#include "ba/run_ba.h"
#include "io/json_file.h"
#include "pipelines/cli_common.h"
#include "pipelines/ground_measurer.h"
#include "pipelines/pipeline_config.h"
#include "vo/run_vo.h"

namespace pavemap {
namespace {

// The flight directory the VO report names, when the report and the directory exist.
std::string VoReportFlight(const std::string& report_path) {
  if (!std::filesystem::is_regular_file(report_path)) return "";
  const nlohmann::json report = ReadJsonFile(report_path);
  if (!report.contains("flight") || !report["flight"].is_string()) return "";
  const std::string flight = report["flight"].get<std::string>();
  return std::filesystem::is_directory(flight) ? flight : "";
}

}  // namespace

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
  auto flight = std::make_shared<std::string>();
  command->add_option("--flight", *flight,
                      "The flight, to measure the ground normals the VO left unmeasured when "
                      "the normal factor needs them (default: the flight named in "
                      "DIRECTORY/vo_report.json, when it is there)")
      ->check(CLI::ExistingDirectory);
  command->add_option("--threads", *threads,
                      "Threads (same as --set ba.num_threads=N); 0 = all cores, results do "
                      "not depend on it");
  AddConfigOptions(command, config_args.get());
  command->callback([options, config_args, threads, flight] {
    const PipelineConfig config =
        LoadPipelineConfig(config_args->config_path, config_args->overrides);
    options->ba = config.ba;
    if (*threads >= 0) options->ba.num_threads = *threads;
    const std::string flight_dir =
        !flight->empty() ? *flight : VoReportFlight(options->directory + "/" + kVoReportFileName);
    if (!flight_dir.empty()) options->measure_ground = FlightGroundMeasurer(flight_dir, config);
    RunBa(*options);
  });
}

}  // namespace pavemap
