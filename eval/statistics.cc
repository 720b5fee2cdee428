#include "eval/statistics.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <nlohmann/json.hpp>
#include <string>

#include "core/error.h"

namespace pavemap {

ErrorStatistics ComputeStatistics(const std::vector<double>& errors) {
  ErrorStatistics s;
  s.count = static_cast<int>(errors.size());
  if (errors.empty()) {
    const double nan = std::numeric_limits<double>::quiet_NaN();
    s.mean = s.median = s.rmse = s.sd = s.min = s.max = nan;
    return s;
  }
  const double n = static_cast<double>(errors.size());
  double sum = 0.0;
  double sum_squares = 0.0;
  s.min = errors.front();
  s.max = errors.front();
  for (double e : errors) {
    sum += e;
    sum_squares += e * e;
    s.min = std::min(s.min, e);
    s.max = std::max(s.max, e);
  }
  s.mean = sum / n;
  s.rmse = std::sqrt(sum_squares / n);
  // Two-pass variance: numerically sound where E[x²] − E[x]² cancels.
  double sum_centered = 0.0;
  for (double e : errors) sum_centered += (e - s.mean) * (e - s.mean);
  s.sd = std::sqrt(sum_centered / n);

  std::vector<double> sorted = errors;
  const size_t middle = sorted.size() / 2;
  std::nth_element(sorted.begin(), sorted.begin() + middle, sorted.end());
  s.median = sorted[middle];
  if (sorted.size() % 2 == 0) {
    const double lower = *std::max_element(sorted.begin(), sorted.begin() + middle);
    s.median = 0.5 * (lower + s.median);
  }
  return s;
}

namespace {

nlohmann::ordered_json NumberOrNull(double value) {
  if (std::isfinite(value)) return value;
  return nullptr;
}

double ReadNumberOrNull(const nlohmann::json& json, const char* key, const std::string& context) {
  const auto it = json.find(key);
  if (it == json.end()) {
    throw InputError(context + ": missing field '" + key + "'");
  }
  if (it->is_null()) return std::numeric_limits<double>::quiet_NaN();
  if (!it->is_number()) {
    throw InputError(context + ": field '" + key + "': expected a number or null");
  }
  return it->get<double>();
}

}  // namespace

nlohmann::ordered_json StatisticsToJson(const ErrorStatistics& s) {
  nlohmann::ordered_json j;
  j["mean"] = NumberOrNull(s.mean);
  j["median"] = NumberOrNull(s.median);
  j["rmse"] = NumberOrNull(s.rmse);
  j["sd"] = NumberOrNull(s.sd);
  j["min"] = NumberOrNull(s.min);
  j["max"] = NumberOrNull(s.max);
  j["count"] = s.count;
  return j;
}

ErrorStatistics StatisticsFromJson(const nlohmann::json& json, const std::string& context) {
  if (!json.is_object()) throw InputError(context + ": expected an object of statistics");
  ErrorStatistics s;
  s.mean = ReadNumberOrNull(json, "mean", context);
  s.median = ReadNumberOrNull(json, "median", context);
  s.rmse = ReadNumberOrNull(json, "rmse", context);
  s.sd = ReadNumberOrNull(json, "sd", context);
  s.min = ReadNumberOrNull(json, "min", context);
  s.max = ReadNumberOrNull(json, "max", context);
  const auto count = json.find("count");
  if (count == json.end() || !count->is_number_integer() || count->get<int>() < 0) {
    throw InputError(context + ": field 'count': expected an integer >= 0");
  }
  s.count = count->get<int>();
  return s;
}

}  // namespace pavemap
