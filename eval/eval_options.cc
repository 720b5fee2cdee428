#include "eval/eval_options.h"

#include <cmath>
#include <nlohmann/json.hpp>
#include <stdexcept>

#include "core/error.h"
#include "core/json_fields.h"

namespace pavemap {

const char* ToString(AlignmentType type) {
  switch (type) {
    case AlignmentType::kSe3:
      return "se3";
    case AlignmentType::kSim3:
      return "sim3";
    case AlignmentType::kNone:
      return "none";
  }
  return "?";
}

AlignmentType ParseAlignmentType(const std::string& name, const std::string& context) {
  if (name == "se3" || name == "SE3") return AlignmentType::kSe3;
  if (name == "sim3" || name == "Sim3") return AlignmentType::kSim3;
  if (name == "none") return AlignmentType::kNone;
  throw InputError(context + ": unknown alignment '" + name +
                   "' (expected 'se3', 'sim3' or 'none')");
}

const char* ToString(DeltaUnit unit) {
  switch (unit) {
    case DeltaUnit::kSamples:
      return "samples";
    case DeltaUnit::kMeters:
      return "m";
    case DeltaUnit::kSeconds:
      return "s";
  }
  return "?";
}

DeltaUnit ParseDeltaUnit(const std::string& name, const std::string& context) {
  if (name == "samples" || name == "frames") return DeltaUnit::kSamples;
  if (name == "m" || name == "meters" || name == "metres") return DeltaUnit::kMeters;
  if (name == "s" || name == "seconds") return DeltaUnit::kSeconds;
  throw InputError(context + ": unknown delta unit '" + name +
                   "' (expected 'samples', 'm' or 's')");
}

const char* ToString(PairsFrom from) {
  switch (from) {
    case PairsFrom::kEstimate:
      return "estimate";
    case PairsFrom::kReference:
      return "reference";
  }
  return "?";
}

PairsFrom ParsePairsFrom(const std::string& name, const std::string& context) {
  if (name == "estimate") return PairsFrom::kEstimate;
  if (name == "reference") return PairsFrom::kReference;
  throw InputError(context + ": unknown pair source '" + name +
                   "' (expected 'estimate' or 'reference')");
}

namespace {

void CheckDelta(double delta, DeltaUnit unit, const char* field) {
  if (!std::isfinite(delta) || delta <= 0.0) {
    throw std::invalid_argument(std::string("field '") + field + "': expected a number > 0");
  }
  if (unit == DeltaUnit::kSamples && delta != std::floor(delta)) {
    throw std::invalid_argument(std::string("field '") + field +
                                "': expected a whole number of samples");
  }
}

}  // namespace

void EvalOptions::Check() const {
  if (!std::isfinite(align_first_s) || align_first_s < 0.0) {
    throw std::invalid_argument("field 'align_first_s': expected a number >= 0 (0 = all)");
  }
  if (!std::isfinite(max_gap_s) || max_gap_s <= 0.0) {
    throw std::invalid_argument("field 'max_gap_s': expected a number > 0");
  }
  if (!std::isfinite(time_offset_s)) {
    throw std::invalid_argument("field 'time_offset_s': expected a finite number");
  }
  CheckDelta(rde_delta, rde_delta_unit, "rde_delta");
  CheckDelta(rpe_delta, rpe_delta_unit, "rpe_delta");
  if (!lever_arm_m.allFinite()) {
    throw std::invalid_argument("field 'lever_arm_m': expected three finite numbers");
  }
  if (!enu_origin.empty()) {
    if (enu_origin.size() != 3) {
      throw std::invalid_argument(
          "field 'enu_origin': expected [] or [latitude_deg, longitude_deg, altitude_m]");
    }
    if (std::abs(enu_origin[0]) > 90.0 || std::abs(enu_origin[1]) > 180.0) {
      throw std::invalid_argument(
          "field 'enu_origin': latitude must be within ±90 and longitude within ±180 degrees");
    }
  }
}

nlohmann::ordered_json EvalOptionsToJson(const EvalOptions& options) {
  nlohmann::ordered_json j;
  j["alignment"] = ToString(options.alignment);
  j["align_first_s"] = options.align_first_s;
  j["max_gap_s"] = options.max_gap_s;
  j["time_offset_s"] = options.time_offset_s;
  j["rde_delta"] = options.rde_delta;
  j["rde_delta_unit"] = ToString(options.rde_delta_unit);
  j["rpe_delta"] = options.rpe_delta;
  j["rpe_delta_unit"] = ToString(options.rpe_delta_unit);
  j["rpe_pairs_from"] = ToString(options.rpe_pairs_from);
  j["lever_arm_m"] = {options.lever_arm_m.x(), options.lever_arm_m.y(), options.lever_arm_m.z()};
  j["enu_origin"] = nlohmann::ordered_json::array();
  for (double value : options.enu_origin) j["enu_origin"].push_back(value);
  return j;
}

void EvalOptionsFromJson(const nlohmann::json& json, const std::string& context,
                         EvalOptions* options) {
  JsonObjectReader reader(json, context);
  std::string text;
  if (reader.Read("alignment", &text)) {
    options->alignment = ParseAlignmentType(text, reader.context() + ": field 'alignment'");
  }
  reader.Read("align_first_s", &options->align_first_s);
  reader.Read("max_gap_s", &options->max_gap_s);
  reader.Read("time_offset_s", &options->time_offset_s);
  reader.Read("rde_delta", &options->rde_delta);
  if (reader.Read("rde_delta_unit", &text)) {
    options->rde_delta_unit = ParseDeltaUnit(text, reader.context() + ": field 'rde_delta_unit'");
  }
  reader.Read("rpe_delta", &options->rpe_delta);
  if (reader.Read("rpe_delta_unit", &text)) {
    options->rpe_delta_unit = ParseDeltaUnit(text, reader.context() + ": field 'rpe_delta_unit'");
  }
  if (reader.Read("rpe_pairs_from", &text)) {
    options->rpe_pairs_from = ParsePairsFrom(text, reader.context() + ": field 'rpe_pairs_from'");
  }
  std::vector<double> values;
  if (reader.Read("lever_arm_m", &values)) {
    if (values.size() != 3) {
      throw InputError(reader.context() + ": field 'lever_arm_m': expected [x, y, z] in metres");
    }
    options->lever_arm_m = Eigen::Vector3d(values[0], values[1], values[2]);
  }
  reader.Read("enu_origin", &options->enu_origin);
  reader.Finish();
  try {
    options->Check();
  } catch (const std::invalid_argument& error) {
    throw InputError(reader.context() + ": " + error.what());
  }
}

}  // namespace pavemap
