#pragma once

// A multirotor following the road: analytic in time (sums of sines along the road's own
// analytic centreline), so position, velocity and acceleration are continuous and exact at any
// time, including the sub-frame times of motion blur. Roll and pitch follow from the thrust
// needed for the acceleration and to overcome drag, plus a small high-frequency jitter.

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <nlohmann/json_fwd.hpp>
#include <string>

#include "core/rigid3d.h"

namespace pavemap {

class RoadScene;

struct TrajectoryOptions {
  // Mean speed along the road (m/s) and its slow relative variation (fraction).
  double speed_mps = 2.0;
  double speed_variation = 0.15;
  // Mean height of the camera above the road (m) and its slow variation (+-, m).
  double height_m = 3.0;
  double height_variation_m = 0.5;
  // Lateral weave about the centreline (+-, m).
  double weave_m = 1.0;
  // Yaw wander about the road direction (+-, degrees).
  double yaw_wander_deg = 10.0;
  // Forward tilt of the camera's optical axis from nadir (degrees).
  double camera_tilt_deg = 0.0;
  // Scale of the acceleration/drag coupling of roll and pitch (1 = physical), drag rate (1/s).
  double attitude_coupling = 1.0;
  double drag_per_s = 0.2;
  // Amplitude of the high-frequency attitude jitter (degrees).
  double jitter_deg = 0.3;
  // Arc length (m) of the road where the flight starts.
  double start_s_m = 0.0;

  void Check() const;
};
nlohmann::ordered_json TrajectoryOptionsToJson(const TrajectoryOptions& options);
void TrajectoryOptionsFromJson(const nlohmann::json& json, const std::string& context,
                               TrajectoryOptions* options);

struct UavState {
  Eigen::Vector3d position_in_world;      // of the left camera, ENU
  Eigen::Vector3d velocity_in_world;
  Eigen::Vector3d acceleration_in_world;
  Rigid3d world_from_body;                // body: x forward, y left, z up
  Rigid3d world_from_left_camera;         // OpenCV camera: x right, y down, z forward
};

class UavTrajectory {
 public:
  UavTrajectory(const TrajectoryOptions& options, const RoadScene& scene, uint64_t seed);

  UavState StateAt(double t) const;
  Rigid3d WorldFromLeftCamera(double t) const { return StateAt(t).world_from_left_camera; }
  // Road-frame x of the UAV at time t (the centreline parameter it flies over).
  double RoadXAt(double t) const;

  const TrajectoryOptions& options() const { return options_; }

 private:
  // A sum of two sines with derivatives: value, first and second derivative.
  struct Wave {
    std::array<double, 2> amplitude{}, omega{}, phase{};
    Eigen::Vector3d Eval(double t) const;
  };

  TrajectoryOptions options_;
  const RoadScene& scene_;
  double x0_ = 0.0;
  double v0_ = 0.0;
  Wave speed_wave_;   // relative speed variation (integrated analytically for x)
  Wave weave_;
  Wave height_;
  Wave yaw_;
  Wave jitter_roll_, jitter_pitch_;
};

}  // namespace pavemap
