#include "geo/gps_log.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <ostream>
#include <utility>

#include "core/median.h"
#include "io/atomic_write.h"
#include "io/csv.h"

namespace pavemap {
namespace {

// Checks one row; returns an empty string when it is good, else what is wrong.
std::string ValidateFix(const CsvTable& table, int row, const GpsFix* previous, GpsFix* fix) {
  static const char* kColumns[] = {"timestamp_s", "latitude_deg", "longitude_deg", "altitude_m"};
  double values[4];
  for (int c = 0; c < 4; ++c) {
    const std::string& text = table.GetString(row, kColumns[c]);
    if (!ParseFiniteDouble(text, &values[c])) {
      return std::string("column '") + kColumns[c] + "': expected a finite number, got '" +
             text + "'";
    }
  }
  fix->timestamp_s = values[0];
  fix->latitude_deg = values[1];
  fix->longitude_deg = values[2];
  fix->altitude_m = values[3];
  fix->line = table.line(row);
  for (const char* column : {"horizontal_sigma_m", "vertical_sigma_m"}) {
    if (!table.HasColumn(column) || table.GetString(row, column).empty()) continue;
    double sigma;
    if (!ParseFiniteDouble(table.GetString(row, column), &sigma) || sigma < 0.0) {
      return std::string("column '") + column + "': expected a non-negative number";
    }
    (column[0] == 'h' ? fix->horizontal_sigma_m : fix->vertical_sigma_m) = sigma;
  }
  if (std::abs(fix->latitude_deg) > 90.0) {
    return "latitude " + std::to_string(fix->latitude_deg) + " outside [-90, 90]";
  }
  if (std::abs(fix->longitude_deg) > 180.0) {
    return "longitude " + std::to_string(fix->longitude_deg) + " outside [-180, 180]";
  }
  if (previous != nullptr && fix->timestamp_s <= previous->timestamp_s) {
    return "timestamp " + std::to_string(fix->timestamp_s) + " not after the previous fix's " +
           std::to_string(previous->timestamp_s) + " (times must be sorted)";
  }
  return "";
}

}  // namespace

std::vector<GpsFix> ReadGpsCsv(const std::string& path, BadInputPolicy policy,
                               std::vector<InputWarning>* warnings) {
  const CsvTable table = ReadCsv(path);
  table.RequireColumns({"timestamp_s", "latitude_deg", "longitude_deg", "altitude_m"});
  std::vector<GpsFix> fixes;
  for (int row = 0; row < table.num_rows(); ++row) {
    GpsFix fix;
    const std::string problem =
        ValidateFix(table, row, fixes.empty() ? nullptr : &fixes.back(), &fix);
    if (problem.empty()) {
      fixes.push_back(fix);
      continue;
    }
    if (policy == BadInputPolicy::kStrict) ThrowInputError(path, table.line(row), problem);
    if (warnings != nullptr) warnings->push_back({path, table.line(row), problem + "; row skipped"});
  }
  return fixes;
}

double GpsGapThresholdS(const std::vector<GpsFix>& fixes) {
  constexpr double kMinGapS = 1.0;
  constexpr double kMedianIntervals = 3.0;
  if (fixes.size() < 2) return kMinGapS;
  std::vector<double> intervals;
  intervals.reserve(fixes.size() - 1);
  for (size_t i = 1; i < fixes.size(); ++i) {
    intervals.push_back(fixes[i].timestamp_s - fixes[i - 1].timestamp_s);
  }
  return std::max(kMinGapS, kMedianIntervals * Median(std::move(intervals)));
}

std::vector<InputWarning> GpsGapWarnings(const std::string& path,
                                         const std::vector<GpsFix>& fixes) {
  std::vector<InputWarning> warnings;
  const double threshold_s = GpsGapThresholdS(fixes);
  char text[256];
  for (size_t i = 1; i < fixes.size(); ++i) {
    const double interval_s = fixes[i].timestamp_s - fixes[i - 1].timestamp_s;
    if (interval_s <= threshold_s) continue;
    std::snprintf(text, sizeof(text),
                  "GPS gap: no fix for %.1f s after line %d (%.3f s to %.3f s; a gap is an "
                  "interval over %.2f s): no reference there",
                  interval_s, fixes[i - 1].line, fixes[i - 1].timestamp_s, fixes[i].timestamp_s,
                  threshold_s);
    warnings.push_back({path, fixes[i].line, text});
  }
  return warnings;
}

std::vector<InputWarning> GpsCoverageWarnings(const std::string& path,
                                              const std::vector<GpsFix>& fixes,
                                              double first_frame_s, double last_frame_s) {
  std::vector<InputWarning> warnings;
  if (fixes.empty()) return warnings;
  const double threshold_s = GpsGapThresholdS(fixes);
  char text[256];
  if (fixes.front().timestamp_s - first_frame_s > threshold_s) {
    std::snprintf(text, sizeof(text),
                  "no GPS fix for the first %.1f s of the flight (frames from %.3f s, first fix "
                  "at %.3f s): no reference there",
                  fixes.front().timestamp_s - first_frame_s, first_frame_s,
                  fixes.front().timestamp_s);
    warnings.push_back({path, fixes.front().line, text});
  }
  if (last_frame_s - fixes.back().timestamp_s > threshold_s) {
    std::snprintf(text, sizeof(text),
                  "no GPS fix for the last %.1f s of the flight (last fix at %.3f s, frames to "
                  "%.3f s): no reference there",
                  last_frame_s - fixes.back().timestamp_s, fixes.back().timestamp_s,
                  last_frame_s);
    warnings.push_back({path, fixes.back().line, text});
  }
  return warnings;
}

std::vector<GpsFix> ReadFlightGpsCsv(const std::string& path, BadInputPolicy policy,
                                     double first_frame_s, double last_frame_s,
                                     std::vector<InputWarning>* warnings) {
  std::vector<GpsFix> fixes = ReadGpsCsv(path, policy, warnings);
  if (fixes.empty()) ThrowInputError(path, "contains no GPS fixes");
  if (fixes.back().timestamp_s < first_frame_s || fixes.front().timestamp_s > last_frame_s) {
    char text[256];
    std::snprintf(text, sizeof(text),
                  "its fixes (%.3f to %.3f s) do not overlap the flight's frames (%.3f to %.3f s "
                  "on the GPS clock): GPS and frames must share one clock (see "
                  "evaluation.time_offset_s)",
                  fixes.front().timestamp_s, fixes.back().timestamp_s, first_frame_s,
                  last_frame_s);
    ThrowInputError(path, text);
  }
  for (const std::vector<InputWarning>& found :
       {GpsGapWarnings(path, fixes),
        GpsCoverageWarnings(path, fixes, first_frame_s, last_frame_s)}) {
    warnings->insert(warnings->end(), found.begin(), found.end());
  }
  return fixes;
}

void WriteGpsCsv(const std::string& path, const std::vector<GpsFix>& fixes) {
  WriteFileAtomically(path, [&](std::ostream& out) {
    out << "timestamp_s,latitude_deg,longitude_deg,altitude_m,horizontal_sigma_m,vertical_sigma_m\n";
    char line[256];
    // A sigma that was not given (< 0) is written as an empty cell, which ReadGpsCsv reads
    // back as "not given".
    const auto sigma_text = [](double sigma) {
      char cell[32] = "";
      if (sigma >= 0.0) std::snprintf(cell, sizeof(cell), "%.3f", sigma);
      return std::string(cell);
    };
    for (const GpsFix& fix : fixes) {
      std::snprintf(line, sizeof(line), "%.6f,%.10f,%.10f,%.4f,", fix.timestamp_s,
                    fix.latitude_deg, fix.longitude_deg, fix.altitude_m);
      out << line << sigma_text(fix.horizontal_sigma_m) << ',' << sigma_text(fix.vertical_sigma_m)
          << '\n';
    }
  });
}

}  // namespace pavemap
