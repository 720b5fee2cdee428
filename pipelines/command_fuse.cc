// `pavemap fuse OUT`: the map stage alone. Dense stereo at the keyframes of OUT's optimised
// sparse map (or of a TUM pose file), fused into OUT/map.ply with damage.csv/.geojson.
// Thin layer over RunFuse in pipelines/fuse_stage.h; options from the "mapping" and "stereo"
// config sections.

#include <CLI/CLI.hpp>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>

#include "pipelines/cli_common.h"
#include "pipelines/fuse_stage.h"

namespace pavemap {

void AddFuseCommand(CLI::App* app) {
  CLI::App* command = app->add_subcommand(
      "fuse", "Fuse keyframe depth with optimised poses into map.ply and damage candidates");
  auto options = std::make_shared<FuseOptions>();
  auto config_args = std::make_shared<ConfigArgs>();
  auto poses_frame = std::make_shared<std::string>("world");
  command->add_option("output", options->output_dir,
                      "Reconstruction output directory (inputs read from it, map written to it)")
      ->required();
  command->add_option("--flight", options->flight_dir,
                      "Flight directory (default: flight_dir of OUT/report.json)");
  command->add_option("--map", options->sparse_map_path,
                      "Sparse map (default: OUT/ba/map_ba.bin, else OUT/vo/map.bin)");
  command->add_option("--poses", options->poses_path,
                      "TUM world_from_cam poses instead of a sparse map (e.g. "
                      "FLIGHT/groundtruth/poses.tum)")
      ->check(CLI::ExistingFile);
  command->add_option("--poses-frame", *poses_frame,
                      "Frame of --poses: world (odometry) or enu (ground truth)");
  command->add_option("--keyframe-spacing", options->keyframe_spacing_m,
                      "With --poses: metres of travel between keyframes");
  command->add_option("--enu-from-world", options->enu_from_world_path,
                      "Alignment JSON (default: OUT/enu_from_world.json when present)");
  command->add_option("--max-keyframes", options->max_keyframes, "Fuse at most N keyframes");
  AddConfigOptions(command, config_args.get());
  command->callback([options, config_args, poses_frame] {
    options->config = LoadPipelineConfig(config_args->config_path, config_args->overrides);
    options->poses_frame = ParsePosesFrame(*poses_frame, "--poses-frame");
    const FuseSummary summary = RunFuse(*options);
    std::cout << FuseSummaryToJson(summary).dump(2) << "\n";
  });
}

}  // namespace pavemap
