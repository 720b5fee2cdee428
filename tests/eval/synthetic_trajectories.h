#pragma once

// Small synthetic trajectories with known truth for the eval tests (fixed seeds).

#include <Eigen/Geometry>
#include <cmath>
#include <random>
#include <vector>

#include "core/rigid3d.h"

namespace pavemap {
namespace testing {

// A drone flight over a road in ENU: 6 m/s along a gently curving road, ±2 m lateral weave,
// ±1.5 m height changes around 20 m, camera looking down with a slow yaw that follows the
// road. world_from_cam poses at `rate_hz` for `duration_s`.
inline std::vector<StampedPose> MakeFlight(double duration_s, double rate_hz,
                                           double start_time_s = 100.0) {
  std::vector<StampedPose> poses;
  const int n = static_cast<int>(std::floor(duration_s * rate_hz)) + 1;
  for (int k = 0; k < n; ++k) {
    const double t = k / rate_hz;
    const double s = 6.0 * t;
    const Eigen::Vector3d position(s, 30.0 * std::sin(s / 120.0) + 2.0 * std::sin(0.7 * t),
                                   20.0 + 1.5 * std::sin(0.21 * t));
    const double yaw = std::atan2(30.0 / 120.0 * std::cos(s / 120.0), 1.0);
    // Camera z (forward) points down, x along the road's right: a nadir camera.
    const Eigen::Quaterniond down(Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitX()));
    const Eigen::Quaterniond rotation =
        Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()) *
        Eigen::AngleAxisd(0.03 * std::sin(0.5 * t), Eigen::Vector3d::UnitY()) * down;
    poses.push_back({start_time_s + t, Rigid3d(rotation, position)});
  }
  return poses;
}

// Applies target_from_source (scale, rotation, translation) to every pose.
inline std::vector<StampedPose> TransformTrajectory(const std::vector<StampedPose>& poses,
                                                    double scale,
                                                    const Eigen::Quaterniond& rotation,
                                                    const Eigen::Vector3d& translation) {
  std::vector<StampedPose> out = poses;
  for (StampedPose& p : out) {
    p.pose = Rigid3d(rotation * p.pose.rotation,
                     scale * (rotation * p.pose.translation) + translation);
  }
  return out;
}

// Positions only (identity rotation), every `step`-th pose, with Gaussian noise of
// `sigma_horizontal` / `sigma_vertical` metres: GPS-like samples of a trajectory.
inline std::vector<StampedPose> GpsLike(const std::vector<StampedPose>& poses, int step,
                                        double sigma_horizontal, double sigma_vertical,
                                        unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> normal(0.0, 1.0);
  std::vector<StampedPose> out;
  for (size_t k = 0; k < poses.size(); k += step) {
    Eigen::Vector3d p = poses[k].pose.translation;
    p.x() += sigma_horizontal * normal(rng);
    p.y() += sigma_horizontal * normal(rng);
    p.z() += sigma_vertical * normal(rng);
    out.push_back({poses[k].timestamp_s, Rigid3d(Eigen::Quaterniond::Identity(), p)});
  }
  return out;
}

}  // namespace testing
}  // namespace pavemap
