#pragma once

#include <string>
#include <vector>

#include "core/error.h"

namespace pavemap {

// One GPS fix, WGS84, on the same clock as the frames.
struct GpsFix {
  double timestamp_s = 0.0;
  double latitude_deg = 0.0;
  double longitude_deg = 0.0;
  double altitude_m = 0.0;
  double horizontal_sigma_m = -1.0;  // < 0: not given
  double vertical_sigma_m = -1.0;
  int line = 0;  // line of gps.csv
};

// Reads gps.csv (header `timestamp_s,latitude_deg,longitude_deg,altitude_m` and optionally
// `horizontal_sigma_m,vertical_sigma_m`). A malformed file (missing column) is always an
// InputError. A bad row (non-numeric, NaN, latitude outside ±90, longitude outside ±180,
// time not after the previous row) is an InputError under `strict`; under `skip` it is
// dropped and recorded in `warnings`.
std::vector<GpsFix> ReadGpsCsv(const std::string& path, BadInputPolicy policy,
                               std::vector<InputWarning>* warnings);

// Atomic write, with the sigma columns.
void WriteGpsCsv(const std::string& path, const std::vector<GpsFix>& fixes);

}  // namespace pavemap
