#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace pavemap {

// A rigid transform target_from_source: x_in_target = rotation * x_in_source + translation.
// Name every instance after the frames it maps, e.g. `cam_from_world`, `world_from_cam`.
struct Rigid3d {
  Eigen::Quaterniond rotation = Eigen::Quaterniond::Identity();
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();

  Rigid3d() = default;
  Rigid3d(const Eigen::Quaterniond& rotation_in, const Eigen::Vector3d& translation_in)
      : rotation(rotation_in.normalized()), translation(translation_in) {}

  Rigid3d Inverse() const;
  Eigen::Matrix<double, 3, 4> ToMatrix() const;
  static Rigid3d FromMatrix(const Eigen::Matrix<double, 3, 4>& matrix);

  Eigen::Vector3d operator*(const Eigen::Vector3d& point) const {
    return rotation * point + translation;
  }
  Rigid3d operator*(const Rigid3d& other) const {
    return Rigid3d(rotation * other.rotation, rotation * other.translation + translation);
  }
};

// Interpolation on SE(3) as evo and the TUM tools do it: slerp for the rotation, linear for
// the translation. t = 0 gives a, t = 1 gives b.
Rigid3d Interpolate(const Rigid3d& a, const Rigid3d& b, double t);

// Angle of the relative rotation between a and b, in radians.
double RotationAngleBetween(const Eigen::Quaterniond& a, const Eigen::Quaterniond& b);

// A timestamped pose of a trajectory. The transform's frames are the trajectory's (for
// trajectory.tum: world_from_cam).
struct StampedPose {
  double timestamp_s = 0.0;
  Rigid3d pose;
};

}  // namespace pavemap
