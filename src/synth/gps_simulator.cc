#include "synth/gps_simulator.h"

#include <cmath>
#include <nlohmann/json.hpp>
#include <stdexcept>

#include "core/error.h"
#include "core/json_fields.h"
#include "synth/noise.h"

namespace pavemap {
namespace {

void RequireNonNegative(const char* field, double value) {
  if (!(value >= 0.0) || !std::isfinite(value)) {
    throw std::invalid_argument(std::string("field '") + field + "': expected a number >= 0");
  }
}

}  // namespace

void GpsSimOptions::Check() const {
  if (!(rate_hz > 0.0 && rate_hz <= 100.0)) {
    throw std::invalid_argument("field 'rate_hz': expected a value in (0, 100]");
  }
  if (!(std::abs(origin_latitude_deg) < 89.0)) {
    throw std::invalid_argument("field 'origin_latitude_deg': expected |latitude| < 89");
  }
  if (!(std::abs(origin_longitude_deg) <= 180.0)) {
    throw std::invalid_argument("field 'origin_longitude_deg': expected |longitude| <= 180");
  }
  if (!std::isfinite(origin_altitude_m)) {
    throw std::invalid_argument("field 'origin_altitude_m': expected a finite number");
  }
  RequireNonNegative("bias_horizontal_m", bias_horizontal_m);
  RequireNonNegative("bias_vertical_m", bias_vertical_m);
  if (!(bias_tau_s > 0.0)) throw std::invalid_argument("field 'bias_tau_s': expected > 0");
  RequireNonNegative("noise_horizontal_m", noise_horizontal_m);
  RequireNonNegative("noise_vertical_m", noise_vertical_m);
  RequireNonNegative("outage_start_s", outage_start_s);
  RequireNonNegative("outage_duration_s", outage_duration_s);
  if (!(outlier_probability >= 0.0 && outlier_probability <= 0.5)) {
    throw std::invalid_argument("field 'outlier_probability': expected a value in [0, 0.5]");
  }
  RequireNonNegative("outlier_magnitude_m", outlier_magnitude_m);
  if (lever_arm_m.size() != 3) {
    throw std::invalid_argument("field 'lever_arm_m': expected [x, y, z]");
  }
}

nlohmann::ordered_json GpsSimOptionsToJson(const GpsSimOptions& options) {
  nlohmann::ordered_json j;
  j["rate_hz"] = options.rate_hz;
  j["origin_latitude_deg"] = options.origin_latitude_deg;
  j["origin_longitude_deg"] = options.origin_longitude_deg;
  j["origin_altitude_m"] = options.origin_altitude_m;
  j["bias_horizontal_m"] = options.bias_horizontal_m;
  j["bias_vertical_m"] = options.bias_vertical_m;
  j["bias_tau_s"] = options.bias_tau_s;
  j["noise_horizontal_m"] = options.noise_horizontal_m;
  j["noise_vertical_m"] = options.noise_vertical_m;
  j["outage_start_s"] = options.outage_start_s;
  j["outage_duration_s"] = options.outage_duration_s;
  j["outlier_probability"] = options.outlier_probability;
  j["outlier_magnitude_m"] = options.outlier_magnitude_m;
  j["lever_arm_m"] = options.lever_arm_m;
  return j;
}

void GpsSimOptionsFromJson(const nlohmann::json& json, const std::string& context,
                           GpsSimOptions* options) {
  JsonObjectReader reader(json, context);
  reader.Read("rate_hz", &options->rate_hz);
  reader.Read("origin_latitude_deg", &options->origin_latitude_deg);
  reader.Read("origin_longitude_deg", &options->origin_longitude_deg);
  reader.Read("origin_altitude_m", &options->origin_altitude_m);
  reader.Read("bias_horizontal_m", &options->bias_horizontal_m);
  reader.Read("bias_vertical_m", &options->bias_vertical_m);
  reader.Read("bias_tau_s", &options->bias_tau_s);
  reader.Read("noise_horizontal_m", &options->noise_horizontal_m);
  reader.Read("noise_vertical_m", &options->noise_vertical_m);
  reader.Read("outage_start_s", &options->outage_start_s);
  reader.Read("outage_duration_s", &options->outage_duration_s);
  reader.Read("outlier_probability", &options->outlier_probability);
  reader.Read("outlier_magnitude_m", &options->outlier_magnitude_m);
  if (reader.Read("lever_arm_m", &options->lever_arm_m) && options->lever_arm_m.size() != 3) {
    throw InputError(reader.context() + ": field 'lever_arm_m': expected [x, y, z]");
  }
  reader.Finish();
}

SimulatedGps SimulateGps(const GpsSimOptions& options, double duration_s,
                         const std::function<Eigen::Vector3d(double)>& antenna_at,
                         uint64_t seed) {
  options.Check();
  synth_internal::Rng rng(seed ^ 0x677073ULL);
  const EnuConverter converter(options.origin());
  const double dt = 1.0 / options.rate_hz;
  // Per-axis sigmas: the horizontal figures are RMS of the 2-D error vector.
  const Eigen::Vector3d bias_sigma(options.bias_horizontal_m / std::sqrt(2.0),
                                   options.bias_horizontal_m / std::sqrt(2.0),
                                   options.bias_vertical_m);
  const Eigen::Vector3d noise_sigma(options.noise_horizontal_m / std::sqrt(2.0),
                                    options.noise_horizontal_m / std::sqrt(2.0),
                                    options.noise_vertical_m);
  const double phi = std::exp(-dt / options.bias_tau_s);
  const double drive = std::sqrt(1.0 - phi * phi);
  // Start the bias in its stationary distribution.
  Eigen::Vector3d bias(rng.Normal() * bias_sigma.x(), rng.Normal() * bias_sigma.y(),
                       rng.Normal() * bias_sigma.z());
  const double horizontal_sigma = std::hypot(options.bias_horizontal_m, options.noise_horizontal_m);
  const double vertical_sigma = std::hypot(options.bias_vertical_m, options.noise_vertical_m);

  SimulatedGps out;
  const long count = static_cast<long>(std::floor(duration_s * options.rate_hz + 1e-9)) + 1;
  for (long k = 0; k < count; ++k) {
    const double t = static_cast<double>(k) / options.rate_hz;
    if (k > 0) {
      for (int a = 0; a < 3; ++a) bias[a] = phi * bias[a] + drive * bias_sigma[a] * rng.Normal();
    }
    Eigen::Vector3d error = bias;
    for (int a = 0; a < 3; ++a) error[a] += noise_sigma[a] * rng.Normal();
    // Draw the outlier decision for every epoch so the sequence does not depend on the outage.
    const bool outlier = rng.Unit() < options.outlier_probability;
    const double outlier_angle = rng.Uniform(-3.141592653589793, 3.141592653589793);
    const double outlier_scale = rng.Uniform(0.7, 1.5);
    if (outlier) {
      const double m = options.outlier_magnitude_m * outlier_scale;
      error += Eigen::Vector3d(m * std::cos(outlier_angle), m * std::sin(outlier_angle), m / 3.0);
    }
    const bool in_outage = options.outage_duration_s > 0.0 && t >= options.outage_start_s &&
                           t < options.outage_start_s + options.outage_duration_s;
    if (in_outage) continue;
    const Eigen::Vector3d truth = antenna_at(t);
    const GeodeticPoint lla = converter.ToGeodetic(truth + error);
    GpsFix fix;
    fix.timestamp_s = t;
    fix.latitude_deg = lla.latitude_deg;
    fix.longitude_deg = lla.longitude_deg;
    fix.altitude_m = lla.altitude_m;
    fix.horizontal_sigma_m = horizontal_sigma;
    fix.vertical_sigma_m = vertical_sigma;
    out.fixes.push_back(fix);
    out.true_antenna_enu.push_back(truth);
    out.error_enu.push_back(error);
    out.is_outlier.push_back(outlier);
  }
  return out;
}

}  // namespace pavemap
