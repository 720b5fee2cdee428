#include "core/json_fields.h"

#include <cmath>
#include <nlohmann/json.hpp>

#include "core/error.h"

namespace pavemap {

JsonObjectReader::JsonObjectReader(const nlohmann::json& object, std::string context)
    : object_(object), context_(std::move(context)) {
  if (!object_.is_object()) {
    throw InputError(context_ + ": expected a JSON object, got " + object_.type_name());
  }
}

const nlohmann::json* JsonObjectReader::Find(const char* key) {
  const auto it = object_.find(key);
  if (it == object_.end()) return nullptr;
  consumed_.insert(key);
  return &*it;
}

const nlohmann::json* JsonObjectReader::Take(const char* key) { return Find(key); }

bool JsonObjectReader::Read(const char* key, double* value) {
  const nlohmann::json* j = Find(key);
  if (j == nullptr) return false;
  if (!j->is_number()) ThrowType(key, "a number");
  *value = j->get<double>();
  if (!std::isfinite(*value)) ThrowType(key, "a finite number");
  return true;
}

bool JsonObjectReader::Read(const char* key, int* value) {
  const nlohmann::json* j = Find(key);
  if (j == nullptr) return false;
  if (!j->is_number_integer()) ThrowType(key, "an integer");
  *value = j->get<int>();
  return true;
}

bool JsonObjectReader::Read(const char* key, bool* value) {
  const nlohmann::json* j = Find(key);
  if (j == nullptr) return false;
  if (!j->is_boolean()) ThrowType(key, "true or false");
  *value = j->get<bool>();
  return true;
}

bool JsonObjectReader::Read(const char* key, std::string* value) {
  const nlohmann::json* j = Find(key);
  if (j == nullptr) return false;
  if (!j->is_string()) ThrowType(key, "a string");
  *value = j->get<std::string>();
  return true;
}

bool JsonObjectReader::Read(const char* key, std::vector<double>* value) {
  const nlohmann::json* j = Find(key);
  if (j == nullptr) return false;
  if (!j->is_array()) ThrowType(key, "an array of numbers");
  value->clear();
  for (const auto& element : *j) {
    if (!element.is_number()) ThrowType(key, "an array of numbers");
    value->push_back(element.get<double>());
  }
  return true;
}

void JsonObjectReader::Finish() const {
  std::string unknown;
  for (auto it = object_.begin(); it != object_.end(); ++it) {
    if (consumed_.count(it.key()) == 0) {
      unknown += (unknown.empty() ? "'" : ", '") + it.key() + "'";
    }
  }
  if (!unknown.empty()) {
    throw InputError(context_ + ": unknown key " + unknown);
  }
}

void JsonObjectReader::ThrowMissing(const char* key) const {
  throw InputError(context_ + ": missing field '" + key + "'");
}

void JsonObjectReader::ThrowType(const char* key, const char* expected) const {
  throw InputError(context_ + ": field '" + key + "': expected " + expected);
}

}  // namespace pavemap
