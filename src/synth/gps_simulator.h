#pragma once

// GPS fixes of a consumer drone receiver (+-1 m class) from the true antenna track: a
// first-order Gauss-Markov bias per axis plus white noise, an optional outage window and
// optional outlier fixes, converted to WGS84 with GeographicLib::LocalCartesian (geo's
// EnuConverter) about the flight's ENU origin.

#include <Eigen/Core>
#include <cstdint>
#include <functional>
#include <nlohmann/json_fwd.hpp>
#include <string>
#include <vector>

#include "geo/enu.h"
#include "geo/gps_log.h"

namespace pavemap {

struct GpsSimOptions {
  // Fix rate (Hz); fixes at k / rate_hz on the frames' clock.
  double rate_hz = 10.0;
  // WGS84 origin of the ENU world.
  double origin_latitude_deg = 22.3364;
  double origin_longitude_deg = 114.2655;
  double origin_altitude_m = 50.0;
  // Gauss-Markov bias: RMS of the horizontal error vector (m), vertical RMS (m), time
  // constant (s).
  double bias_horizontal_m = 0.7;
  double bias_vertical_m = 1.2;
  double bias_tau_s = 30.0;
  // White noise: RMS of the horizontal error vector (m), vertical (m).
  double noise_horizontal_m = 0.2;
  double noise_vertical_m = 0.4;
  // No fixes in [outage_start_s, outage_start_s + outage_duration_s); duration 0: none.
  double outage_start_s = 0.0;
  double outage_duration_s = 0.0;
  // Probability that a fix is an outlier, displaced by outlier_magnitude_m in a random
  // horizontal direction (and a third of it vertically).
  double outlier_probability = 0.0;
  double outlier_magnitude_m = 8.0;
  // GPS antenna in the left-camera frame (m); written to calibration.json.
  std::vector<double> lever_arm_m = {0.0, 0.0, 0.0};

  void Check() const;
  GeodeticPoint origin() const {
    return GeodeticPoint{origin_latitude_deg, origin_longitude_deg, origin_altitude_m};
  }
  Eigen::Vector3d lever_arm() const {
    return Eigen::Vector3d(lever_arm_m[0], lever_arm_m[1], lever_arm_m[2]);
  }
};
nlohmann::ordered_json GpsSimOptionsToJson(const GpsSimOptions& options);
void GpsSimOptionsFromJson(const nlohmann::json& json, const std::string& context,
                           GpsSimOptions* options);

struct SimulatedGps {
  std::vector<GpsFix> fixes;
  // Per fix: the true antenna position (ENU) and the error that was added (ENU), for tests.
  std::vector<Eigen::Vector3d> true_antenna_enu;
  std::vector<Eigen::Vector3d> error_enu;
  std::vector<bool> is_outlier;
};

// `antenna_at(t)` gives the true antenna position in ENU. Fixes cover [0, duration_s].
SimulatedGps SimulateGps(const GpsSimOptions& options, double duration_s,
                         const std::function<Eigen::Vector3d(double)>& antenna_at,
                         uint64_t seed);

}  // namespace pavemap
