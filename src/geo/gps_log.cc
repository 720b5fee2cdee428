#include "geo/gps_log.h"

#include <cmath>
#include <cstdio>
#include <ostream>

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
