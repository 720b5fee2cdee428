#pragma once

#include <nlohmann/json_fwd.hpp>
#include <string>
#include <vector>

namespace pavemap {

// Summary of a set of errors, as in the paper's tables and evo's `stats`.
struct ErrorStatistics {
  double mean = 0.0;
  double median = 0.0;  // of an even count: the mean of the two middle values (numpy)
  double rmse = 0.0;
  double sd = 0.0;  // population standard deviation (numpy.std, ddof = 0)
  double min = 0.0;
  double max = 0.0;
  int count = 0;  // 0: every other field is NaN
};

// Statistics of `errors` (any order). Empty input gives count 0 and NaN fields.
ErrorStatistics ComputeStatistics(const std::vector<double>& errors);

// {"mean":…, "median":…, "rmse":…, "sd":…, "min":…, "max":…, "count":…}; NaN as null.
nlohmann::ordered_json StatisticsToJson(const ErrorStatistics& statistics);
// Reads the same layout (null → NaN); InputError naming `context` on a bad field.
ErrorStatistics StatisticsFromJson(const nlohmann::json& json, const std::string& context);

}  // namespace pavemap
