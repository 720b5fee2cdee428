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

// Stretches without a fix inside the GPS log, as warnings naming `path` and the line of the
// fix after the gap: consecutive fixes further apart than GpsGapThresholdS. A GPS outage is
// a normal event (a bridge, a tunnel), not bad input, so it is no error under any policy;
// but the evaluation and the ENU fit have no reference there, which the user should know.
// `fixes` sorted, as ReadGpsCsv returns them.
std::vector<InputWarning> GpsGapWarnings(const std::string& path,
                                         const std::vector<GpsFix>& fixes);

// The same for the ends of the flight: no fix within GpsGapThresholdS of its first or last
// frame. Nothing for an empty log (ReadFlightGpsCsv rejects one).
std::vector<InputWarning> GpsCoverageWarnings(const std::string& path,
                                              const std::vector<GpsFix>& fixes,
                                              double first_frame_s, double last_frame_s);

// What a flight's gps.csv has to say before a run: ReadGpsCsv under `policy` (which throws
// under strict), then its gaps and the ends of the flight [first_frame_s, last_frame_s] (its
// first and last frame on the GPS clock) it does not cover, appended to `warnings` after the
// skipped rows. InputErrors under either policy: a log without a single usable fix, and one
// whose fixes do not overlap the frames at all (two clocks, e.g. UNIX time against time since
// the start): the evaluation and the georeferencing would fail after the VO and the BA.
std::vector<GpsFix> ReadFlightGpsCsv(const std::string& path, BadInputPolicy policy,
                                     double first_frame_s, double last_frame_s,
                                     std::vector<InputWarning>* warnings);

// The longest interval between fixes that is not a gap: 3 × the median interval (two or
// more fixes missing, well above a receiver's timing jitter), at least 1 s (a 10 Hz receiver
// that drops a fix or two has not lost the flight). 1 s for fewer than two fixes.
double GpsGapThresholdS(const std::vector<GpsFix>& fixes);

// Atomic write, with the sigma columns.
void WriteGpsCsv(const std::string& path, const std::vector<GpsFix>& fixes);

}  // namespace pavemap
