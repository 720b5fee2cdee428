// `pavemap vo FLIGHT -o OUT`: the stereo VO as a stage of its own. Streams the flight through
// StereoOdometry (src/vo/run_vo.h) with, per frame, the ground normal n_k from the stereo
// stage (sparse row matches + plane fit + photometric refinement, SGBM only as the fallback;
// src/stereo) and, with --dense-prior, the
// full-resolution disparity as the stereo-matching prior. Writes OUT/map.bin,
// trajectory.tum, keyframes.tum, vo_report.json and config_used.json.

#include <CLI/CLI.hpp>
#include <memory>
#include <nlohmann/json.hpp>

#include "io/atomic_write.h"
#include "io/json_file.h"
#include "pipelines/cli_common.h"
#include "pipelines/ground_measurer.h"
#include "pipelines/pipeline_config.h"
#include "stereo/stereo_matcher.h"
#include "vo/run_vo.h"

namespace pavemap {

void AddVoCommand(CLI::App* app) {
  CLI::App* command = app->add_subcommand(
      "vo", "Stereo visual odometry with the ground-normal factor (map.bin, trajectory.tum)");
  auto options = std::make_shared<VoRunOptions>();
  auto config_args = std::make_shared<ConfigArgs>();
  auto dense_prior = std::make_shared<bool>(false);
  auto no_normals = std::make_shared<bool>(false);
  command->add_option("flight", options->flight_dir, "Flight directory")->required();
  command->add_option("-o,--output", options->output_dir, "Output directory")->required();
  command->add_option("--max-frames", options->max_frames, "Only the first N frames (0 = all)");
  command->add_flag("--dense-prior", *dense_prior,
                    "Compute the full-resolution disparity per frame as the stereo prior "
                    "(slower; the plane fit alone is the default)");
  command->add_flag("--no-normals", *no_normals,
                    "Do not measure ground normals (no normal factor, whatever vo.normal_weight)");
  AddConfigOptions(command, config_args.get());
  command->callback([options, config_args, dense_prior, no_normals] {
    const PipelineConfig config =
        LoadPipelineConfig(config_args->config_path, config_args->overrides);
    options->input = config.input;
    options->vo = config.vo;
    CreateDirectories(options->output_dir);
    WriteJsonFile(options->output_dir + "/config_used.json", PipelineConfigToJson(config));
    std::unique_ptr<StereoMatcher> matcher;
    VoFramePreprocessor preprocess;
    VoGroundMeasurer measure_ground;
    if (!*no_normals || *dense_prior) {
      const FlightReader probe(options->flight_dir, options->input);
      matcher = std::make_unique<StereoMatcher>(probe.rig(), config.stereo);
    }
    const StereoMatcher* stereo = matcher.get();
    const bool dense = *dense_prior;
    const bool normals = !*no_normals;
    // With the VO's normal factor every frame needs its ground before it is tracked; without,
    // only the keyframes (RunVo measures those after they are made).
    const bool every_frame = options->vo.normal_weight > 0.0;
    if (dense) {
      // One dense pass gives the prior and, when every frame needs it, the plane.
      const bool plane_too = normals && every_frame;
      preprocess = [stereo, plane_too](const StereoFrame& frame, VoFrameInput* input) {
        StereoOutputs outputs;
        outputs.plane = plane_too;
        const FrameStereo result = stereo->Compute(frame.left_gray, frame.right_gray, outputs);
        if (result.ok) input->disparity = result.disparity;
        if (plane_too) input->ground = GroundFromPlane(result.plane);
      };
    }
    if (normals && !(dense && every_frame)) {
      // The keyframes' with the dense prior come from the dense disparity's plane too.
      measure_ground = [stereo, dense](const cv::Mat& left_gray, const cv::Mat& right_gray) {
        if (!dense) return MeasureGround(*stereo, left_gray, right_gray);
        StereoOutputs outputs;
        outputs.plane = true;
        return GroundFromPlane(stereo->Compute(left_gray, right_gray, outputs).plane);
      };
    }
    RunVo(*options, preprocess, measure_ground);
  });
}

}  // namespace pavemap
