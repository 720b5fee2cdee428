#include "synth/uav_trajectory.h"

#include <cmath>
#include <nlohmann/json.hpp>
#include <stdexcept>

#include "core/json_fields.h"
#include "synth/noise.h"
#include "synth/road_scene.h"

namespace pavemap {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kDegToRad = kPi / 180.0;
constexpr double kGravity = 9.81;

void RequireRange(const char* field, double value, double lo, double hi) {
  if (!(value >= lo && value <= hi)) {
    throw std::invalid_argument(std::string("field '") + field + "': expected a value in [" +
                                std::to_string(lo) + ", " + std::to_string(hi) + "], got " +
                                std::to_string(value));
  }
}

}  // namespace

void TrajectoryOptions::Check() const {
  RequireRange("speed_mps", speed_mps, 0.1, 20.0);
  RequireRange("speed_variation", speed_variation, 0.0, 0.5);
  RequireRange("height_m", height_m, 0.5, 30.0);
  RequireRange("height_variation_m", height_variation_m, 0.0, 0.5 * height_m);
  RequireRange("weave_m", weave_m, 0.0, 5.0);
  RequireRange("yaw_wander_deg", yaw_wander_deg, 0.0, 45.0);
  RequireRange("camera_tilt_deg", camera_tilt_deg, -30.0, 30.0);
  RequireRange("attitude_coupling", attitude_coupling, 0.0, 5.0);
  RequireRange("drag_per_s", drag_per_s, 0.0, 2.0);
  RequireRange("jitter_deg", jitter_deg, 0.0, 5.0);
  if (!std::isfinite(start_s_m)) throw std::invalid_argument("field 'start_s_m': expected finite");
}

nlohmann::ordered_json TrajectoryOptionsToJson(const TrajectoryOptions& options) {
  nlohmann::ordered_json j;
  j["speed_mps"] = options.speed_mps;
  j["speed_variation"] = options.speed_variation;
  j["height_m"] = options.height_m;
  j["height_variation_m"] = options.height_variation_m;
  j["weave_m"] = options.weave_m;
  j["yaw_wander_deg"] = options.yaw_wander_deg;
  j["camera_tilt_deg"] = options.camera_tilt_deg;
  j["attitude_coupling"] = options.attitude_coupling;
  j["drag_per_s"] = options.drag_per_s;
  j["jitter_deg"] = options.jitter_deg;
  j["start_s_m"] = options.start_s_m;
  return j;
}

void TrajectoryOptionsFromJson(const nlohmann::json& json, const std::string& context,
                               TrajectoryOptions* options) {
  JsonObjectReader reader(json, context);
  reader.Read("speed_mps", &options->speed_mps);
  reader.Read("speed_variation", &options->speed_variation);
  reader.Read("height_m", &options->height_m);
  reader.Read("height_variation_m", &options->height_variation_m);
  reader.Read("weave_m", &options->weave_m);
  reader.Read("yaw_wander_deg", &options->yaw_wander_deg);
  reader.Read("camera_tilt_deg", &options->camera_tilt_deg);
  reader.Read("attitude_coupling", &options->attitude_coupling);
  reader.Read("drag_per_s", &options->drag_per_s);
  reader.Read("jitter_deg", &options->jitter_deg);
  reader.Read("start_s_m", &options->start_s_m);
  reader.Finish();
}

Eigen::Vector3d UavTrajectory::Wave::Eval(double t) const {
  Eigen::Vector3d out = Eigen::Vector3d::Zero();
  for (int i = 0; i < 2; ++i) {
    const double arg = omega[i] * t + phase[i];
    out.x() += amplitude[i] * std::sin(arg);
    out.y() += amplitude[i] * omega[i] * std::cos(arg);
    out.z() -= amplitude[i] * omega[i] * omega[i] * std::sin(arg);
  }
  return out;
}

UavTrajectory::UavTrajectory(const TrajectoryOptions& options, const RoadScene& scene,
                             uint64_t seed)
    : options_(options), scene_(scene) {
  options_.Check();
  synth_internal::Rng rng(seed ^ 0x666c6967ULL);
  auto make_wave = [&](double amplitude, double period_lo, double period_hi, double share) {
    Wave wave;
    wave.amplitude = {amplitude * share, amplitude * (1.0 - share)};
    wave.omega = {2.0 * kPi / rng.Uniform(period_lo, period_hi),
                  2.0 * kPi / rng.Uniform(period_lo * 0.5, period_hi * 0.5)};
    wave.phase = {rng.Uniform(0.0, 2.0 * kPi), rng.Uniform(0.0, 2.0 * kPi)};
    return wave;
  };
  speed_wave_ = make_wave(options_.speed_variation, 15.0, 40.0, 0.7);
  weave_ = make_wave(options_.weave_m, 12.0, 30.0, 0.75);
  height_ = make_wave(options_.height_variation_m, 12.0, 30.0, 0.7);
  yaw_ = make_wave(options_.yaw_wander_deg * kDegToRad, 10.0, 30.0, 0.6);
  jitter_roll_ = make_wave(options_.jitter_deg * kDegToRad, 0.3, 0.8, 0.5);
  jitter_pitch_ = make_wave(options_.jitter_deg * kDegToRad, 0.3, 0.8, 0.5);

  const Eigen::Vector2d start = scene_.EnuFromRoadCoordinates(options_.start_s_m, 0.0);
  x0_ = scene_.RoadFromEnu(start.x(), start.y()).x();
  const double slope = scene_.CentrelineSlope(x0_);
  v0_ = options_.speed_mps / std::sqrt(1.0 + slope * slope);
}

double UavTrajectory::RoadXAt(double t) const {
  // x(t) = x0 + v0 (t + sum a_i/w_i (sin(w_i t + p_i) - sin p_i)): the integral of
  // v0 (1 + sum a_i cos(w_i t + p_i)).
  double x = x0_ + v0_ * t;
  for (int i = 0; i < 2; ++i) {
    x += v0_ * speed_wave_.amplitude[i] / speed_wave_.omega[i] *
         (std::sin(speed_wave_.omega[i] * t + speed_wave_.phase[i]) -
          std::sin(speed_wave_.phase[i]));
  }
  return x;
}

UavState UavTrajectory::StateAt(double t) const {
  // Along-road parameter and its derivatives.
  const double x = RoadXAt(t);
  double xd = v0_, xdd = 0.0;
  for (int i = 0; i < 2; ++i) {
    const double arg = speed_wave_.omega[i] * t + speed_wave_.phase[i];
    xd += v0_ * speed_wave_.amplitude[i] * std::cos(arg);
    xdd -= v0_ * speed_wave_.amplitude[i] * speed_wave_.omega[i] * std::sin(arg);
  }
  const Eigen::Vector3d w = weave_.Eval(t);
  const Eigen::Vector3d h = height_.Eval(t);
  const double f = scene_.CentrelineY(x);
  const double f1 = scene_.CentrelineSlope(x);
  const double f2 = scene_.CentrelineCurvatureTerm(x);
  const double g = scene_.ProfileZ(x);
  const double g1 = scene_.ProfileSlope(x);
  const double g2 = scene_.ProfileSecond(x);
  // Road frame: y = F(x) + weave, z = G(x) + height.
  const double y = f + w.x();
  const double yd = f1 * xd + w.y();
  const double ydd = f2 * xd * xd + f1 * xdd + w.z();
  const double z = g + options_.height_m + h.x();
  const double zd = g1 * xd + h.y();
  const double zdd = g2 * xd * xd + g1 * xdd + h.z();

  auto to_enu = [&](double a, double b, double c) {
    const Eigen::Vector2d xy = scene_.EnuFromRoad(a, b);
    return Eigen::Vector3d(xy.x(), xy.y(), c);
  };
  UavState state;
  state.position_in_world = to_enu(x, y, z);
  state.velocity_in_world = to_enu(xd, yd, zd);
  state.acceleration_in_world = to_enu(xdd, ydd, zdd);

  // Thrust direction: gravity plus the (scaled) acceleration and drag compensation.
  const Eigen::Vector3d thrust =
      Eigen::Vector3d(0.0, 0.0, kGravity) +
      options_.attitude_coupling *
          (state.acceleration_in_world + options_.drag_per_s * state.velocity_in_world);
  const Eigen::Vector3d z_body = thrust.normalized();
  const double yaw = scene_.HeadingAt(x) + yaw_.Eval(t).x();
  const Eigen::Vector3d heading(std::cos(yaw), std::sin(yaw), 0.0);
  const Eigen::Vector3d x_body = (heading - heading.dot(z_body) * z_body).normalized();
  const Eigen::Vector3d y_body = z_body.cross(x_body);
  Eigen::Matrix3d world_from_body;
  world_from_body.col(0) = x_body;
  world_from_body.col(1) = y_body;
  world_from_body.col(2) = z_body;
  const Eigen::Matrix3d jitter =
      (Eigen::AngleAxisd(jitter_roll_.Eval(t).x(), Eigen::Vector3d::UnitX()) *
       Eigen::AngleAxisd(jitter_pitch_.Eval(t).x(), Eigen::Vector3d::UnitY()))
          .toRotationMatrix();
  world_from_body = world_from_body * jitter;

  // Camera looking down, image top towards the flight direction, tilted forward by alpha:
  // x_cam = -y_body (right), z_cam = sin(a) x_body - cos(a) z_body, y_cam = z_cam x x_cam.
  const double alpha = options_.camera_tilt_deg * kDegToRad;
  Eigen::Matrix3d body_from_cam;
  body_from_cam.col(0) = Eigen::Vector3d(0.0, -1.0, 0.0);
  body_from_cam.col(2) = Eigen::Vector3d(std::sin(alpha), 0.0, -std::cos(alpha));
  body_from_cam.col(1) = body_from_cam.col(2).cross(body_from_cam.col(0));

  state.world_from_body = Rigid3d(Eigen::Quaterniond(world_from_body), state.position_in_world);
  state.world_from_left_camera =
      Rigid3d(Eigen::Quaterniond(world_from_body * body_from_cam), state.position_in_world);
  return state;
}

}  // namespace pavemap
