#pragma once

#include <stdexcept>
#include <string>

namespace pavemap {

// Bad input or configuration: the message names the file, the line or field, and what was
// expected. Caught in main, which prints it on one line and exits non-zero.
class InputError : public std::runtime_error {
 public:
  explicit InputError(const std::string& message) : std::runtime_error(message) {}
};

// "<path>: <what>"
[[noreturn]] void ThrowInputError(const std::string& path, const std::string& what);
// "<path>:<line>: <what>" (line is 1-based).
[[noreturn]] void ThrowInputError(const std::string& path, int line, const std::string& what);

}  // namespace pavemap

namespace pavemap {

// A recoverable problem met under the `skip` bad-input policy (a corrupt frame, a GPS outlier
// row): the item was dropped and the run went on. Recorded in report.json.
struct InputWarning {
  std::string file;
  int line = 0;  // 1-based; 0 when the problem is not tied to a line
  std::string message;
};
// "file:line: message" ("file: message" without a line), as messages name places.
std::string ToString(const InputWarning& warning);

// What to do with a recoverable problem inside a long flight.
enum class BadInputPolicy {
  kStrict,  // fail with an InputError
  kSkip,    // drop the item, record an InputWarning
};
const char* ToString(BadInputPolicy policy);
// Throws InputError naming `context` for an unknown name.
BadInputPolicy ParseBadInputPolicy(const std::string& name, const std::string& context);

}  // namespace pavemap
