#pragma once

#include <nlohmann/json_fwd.hpp>
#include <string>
#include <vector>

#include "core/error.h"

namespace pavemap {

// Parses a JSON file; InputError naming the file (and the parser's byte position) when it is
// missing or malformed.
nlohmann::json ReadJsonFile(const std::string& path);
// Pretty-printed, atomic.
void WriteJsonFile(const std::string& path, const nlohmann::json& value);
void WriteJsonFile(const std::string& path, const nlohmann::ordered_json& value);

// [{"file": ..., "line": ..., "message": ...}, ...] for report.json's "warnings".
nlohmann::ordered_json InputWarningsToJson(const std::vector<InputWarning>& warnings);

}  // namespace pavemap
