#include "io/json_file.h"

#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "core/error.h"
#include "io/atomic_write.h"

namespace pavemap {

nlohmann::json ReadJsonFile(const std::string& path) {
  std::ifstream in(path);
  if (!in) ThrowInputError(path, "cannot open (missing or unreadable)");
  std::stringstream buffer;
  buffer << in.rdbuf();
  try {
    return nlohmann::json::parse(buffer.str());
  } catch (const nlohmann::json::parse_error& error) {
    ThrowInputError(path, std::string("malformed JSON: ") + error.what());
  }
}

void WriteJsonFile(const std::string& path, const nlohmann::json& value) {
  WriteFileAtomically(path, value.dump(2) + "\n");
}

void WriteJsonFile(const std::string& path, const nlohmann::ordered_json& value) {
  WriteFileAtomically(path, value.dump(2) + "\n");
}

nlohmann::ordered_json InputWarningsToJson(const std::vector<InputWarning>& warnings) {
  nlohmann::ordered_json array = nlohmann::ordered_json::array();
  for (const InputWarning& warning : warnings) {
    nlohmann::ordered_json j;
    j["file"] = warning.file;
    j["line"] = warning.line;
    j["message"] = warning.message;
    array.push_back(j);
  }
  return array;
}

}  // namespace pavemap
