#pragma once

// Every option of a reconstruction, one section per stage. configs/default.json is exactly
// PipelineConfig{} (a test fails if they drift); `--config` files and `--set section.key=v`
// overrides are applied on top of the defaults, unknown keys are errors that name them.

#include <nlohmann/json_fwd.hpp>
#include <string>
#include <vector>

#include "ba/ba_options.h"
#include "eval/eval_options.h"
#include "io/flight_reader.h"
#include "mapping/mapping_options.h"
#include "stereo/motion_stereo.h"
#include "stereo/stereo_options.h"
#include "vo/vo_options.h"

namespace pavemap {

struct PipelineConfig {
  FlightReaderOptions input;
  StereoOptions stereo;
  VoOptions vo;
  BaOptions ba;
  EvalOptions evaluation;
  MappingOptions mapping;
  MotionStereoOptions motion_stereo;

  void Check() const;
};

nlohmann::ordered_json PipelineConfigToJson(const PipelineConfig& config);
// `context` names the source for messages (a file path, "--set").
PipelineConfig PipelineConfigFromJson(const nlohmann::json& json, const std::string& context);

// Defaults, then the JSON file (if not empty), then each "section.key=value" override (the
// value is parsed as JSON when it parses, else taken as a string).
PipelineConfig LoadPipelineConfig(const std::string& config_path,
                                  const std::vector<std::string>& overrides);

// The JSON text of a config exactly as configs/default.json holds it (2-space indent,
// sections in PipelineConfig order, trailing newline).
std::string PipelineConfigToText(const PipelineConfig& config);

// "section.key = default" lines of every option, for --help.
std::string DescribePipelineConfig();

}  // namespace pavemap
