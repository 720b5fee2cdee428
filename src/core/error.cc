#include "core/error.h"

namespace pavemap {

void ThrowInputError(const std::string& path, const std::string& what) {
  throw InputError(path + ": " + what);
}

void ThrowInputError(const std::string& path, int line, const std::string& what) {
  throw InputError(path + ":" + std::to_string(line) + ": " + what);
}

}  // namespace pavemap

namespace pavemap {

std::string ToString(const InputWarning& warning) {
  return warning.file + (warning.line > 0 ? ":" + std::to_string(warning.line) : "") + ": " +
         warning.message;
}

const char* ToString(BadInputPolicy policy) {
  switch (policy) {
    case BadInputPolicy::kStrict:
      return "strict";
    case BadInputPolicy::kSkip:
      return "skip";
  }
  return "?";
}

BadInputPolicy ParseBadInputPolicy(const std::string& name, const std::string& context) {
  if (name == "strict") return BadInputPolicy::kStrict;
  if (name == "skip") return BadInputPolicy::kSkip;
  throw InputError(context + ": unknown bad-input policy '" + name +
                   "' (expected 'strict' or 'skip')");
}

}  // namespace pavemap
