#include "pipelines/pipeline_config.h"

#include <nlohmann/json.hpp>

#include "core/error.h"
#include "core/json_fields.h"
#include "io/json_file.h"

namespace pavemap {
namespace {

void FlattenInto(const nlohmann::ordered_json& j, const std::string& prefix, std::string* out) {
  for (auto it = j.begin(); it != j.end(); ++it) {
    const std::string key = prefix.empty() ? it.key() : prefix + "." + it.key();
    if (it->is_object()) {
      FlattenInto(*it, key, out);
    } else {
      *out += "  " + key + " = " + it->dump() + "\n";
    }
  }
}

}  // namespace

void PipelineConfig::Check() const {
  input.Check();
  stereo.Check();
  vo.Check();
  ba.Check();
  evaluation.Check();
  mapping.Check();
  motion_stereo.Check();
}

nlohmann::ordered_json PipelineConfigToJson(const PipelineConfig& config) {
  nlohmann::ordered_json j;
  j["input"] = FlightReaderOptionsToJson(config.input);
  j["stereo"] = StereoOptionsToJson(config.stereo);
  j["vo"] = VoOptionsToJson(config.vo);
  j["ba"] = BaOptionsToJson(config.ba);
  j["evaluation"] = EvalOptionsToJson(config.evaluation);
  j["mapping"] = MappingOptionsToJson(config.mapping);
  j["motion_stereo"] = MotionStereoOptionsToJson(config.motion_stereo);
  return j;
}

PipelineConfig PipelineConfigFromJson(const nlohmann::json& json, const std::string& context) {
  PipelineConfig config;
  JsonObjectReader reader(json, context);
  if (const nlohmann::json* section = reader.Take("input")) {
    FlightReaderOptionsFromJson(*section, context + ": section 'input'", &config.input);
  }
  if (const nlohmann::json* section = reader.Take("stereo")) {
    StereoOptionsFromJson(*section, context + ": section 'stereo'", &config.stereo);
  }
  if (const nlohmann::json* section = reader.Take("vo")) {
    VoOptionsFromJson(*section, context + ": section 'vo'", &config.vo);
  }
  if (const nlohmann::json* section = reader.Take("ba")) {
    BaOptionsFromJson(*section, context + ": section 'ba'", &config.ba);
  }
  if (const nlohmann::json* section = reader.Take("evaluation")) {
    EvalOptionsFromJson(*section, context + ": section 'evaluation'", &config.evaluation);
  }
  if (const nlohmann::json* section = reader.Take("mapping")) {
    MappingOptionsFromJson(*section, context + ": section 'mapping'", &config.mapping);
  }
  if (const nlohmann::json* section = reader.Take("motion_stereo")) {
    MotionStereoOptionsFromJson(*section, context + ": section 'motion_stereo'",
                                &config.motion_stereo);
  }
  reader.Finish();
  try {
    config.Check();
  } catch (const std::invalid_argument& error) {
    throw InputError(context + ": " + error.what());
  }
  return config;
}

PipelineConfig LoadPipelineConfig(const std::string& config_path,
                                  const std::vector<std::string>& overrides) {
  nlohmann::json merged = nlohmann::json::object();
  std::string context = "defaults";
  if (!config_path.empty()) {
    merged = ReadJsonFile(config_path);
    context = config_path;
    // Validate the file alone first so its errors name the file, not "--set".
    PipelineConfigFromJson(merged, config_path);
  }
  for (const std::string& assignment : overrides) {
    const size_t equals = assignment.find('=');
    const size_t dot = assignment.find('.');
    if (equals == std::string::npos || dot == std::string::npos || dot > equals) {
      throw InputError("--set '" + assignment + "': expected section.key=value");
    }
    const std::string path = assignment.substr(0, equals);
    const std::string text = assignment.substr(equals + 1);
    nlohmann::json value;
    try {
      value = nlohmann::json::parse(text);
    } catch (const nlohmann::json::parse_error&) {
      value = text;  // a bare string such as --set input.layout=kitti
    }
    nlohmann::json* node = &merged;
    size_t start = 0;
    while (true) {
      const size_t next = path.find('.', start);
      const std::string key = path.substr(start, next - start);
      if (next == std::string::npos) {
        (*node)[key] = value;
        break;
      }
      if (!node->contains(key)) (*node)[key] = nlohmann::json::object();
      node = &(*node)[key];
      start = next + 1;
    }
    context = "--set " + assignment;
    PipelineConfigFromJson(merged, context);
  }
  return PipelineConfigFromJson(merged, context);
}

std::string PipelineConfigToText(const PipelineConfig& config) {
  return PipelineConfigToJson(config).dump(2) + "\n";
}

std::string DescribePipelineConfig() {
  std::string text;
  FlattenInto(PipelineConfigToJson(PipelineConfig{}), "", &text);
  return text;
}

}  // namespace pavemap
