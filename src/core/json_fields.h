#pragma once

// Strict reading of JSON objects into options structs: every key must be known (an unknown
// key is an InputError that names it), types are checked, missing keys keep their defaults
// unless read with Require. Only the forward declarations of nlohmann::json are included, so
// options headers stay light.

#include <nlohmann/json_fwd.hpp>

#include <set>
#include <string>
#include <vector>

namespace pavemap {

class JsonObjectReader {
 public:
  // `context` names where the object came from, e.g. "config.json: section 'stereo'".
  JsonObjectReader(const nlohmann::json& object, std::string context);

  // Each returns true when the key was present. Optional: a missing key keeps *value.
  bool Read(const char* key, double* value);
  bool Read(const char* key, int* value);
  bool Read(const char* key, bool* value);
  bool Read(const char* key, std::string* value);
  bool Read(const char* key, std::vector<double>* value);
  // Same, but a missing key is an InputError.
  template <typename T>
  void Require(const char* key, T* value) {
    if (!Read(key, value)) ThrowMissing(key);
  }
  // A nested object or other value, marked as consumed; nullptr when absent.
  const nlohmann::json* Take(const char* key);

  // Throws InputError naming every key that was never read.
  void Finish() const;

  const std::string& context() const { return context_; }

 private:
  [[noreturn]] void ThrowMissing(const char* key) const;
  [[noreturn]] void ThrowType(const char* key, const char* expected) const;
  const nlohmann::json* Find(const char* key);

  const nlohmann::json& object_;
  std::string context_;
  std::set<std::string> consumed_;
};

}  // namespace pavemap
