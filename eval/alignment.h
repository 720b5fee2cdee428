#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <string>
#include <vector>

#include "core/rigid3d.h"
#include "eval/eval_options.h"

namespace pavemap {

// A similarity target_from_source: x_in_target = scale * (rotation * x_in_source) + translation.
// With scale 1 it is a Rigid3d (ToRigid3d). Named after its frames, e.g. `enu_from_world`.
struct Sim3d {
  double scale = 1.0;
  Eigen::Quaterniond rotation = Eigen::Quaterniond::Identity();
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();

  Eigen::Vector3d operator*(const Eigen::Vector3d& point_in_source) const {
    return scale * (rotation * point_in_source) + translation;
  }
  // Maps a pose source_from_cam to target_from_cam: the camera's position is mapped as a
  // point, its orientation rotated (the scale does not enter the rotation).
  Rigid3d TransformPose(const Rigid3d& source_from_cam) const;
  Sim3d Inverse() const;
  // The rigid part; meaningful when scale == 1 (SE(3) alignments).
  Rigid3d ToRigid3d() const { return Rigid3d(rotation, translation); }
  Eigen::Matrix4d ToMatrix() const;
  static Sim3d FromRigid3d(const Rigid3d& rigid);
};

// What the alignment fit found, besides the transform.
struct PointAlignment {
  Sim3d target_from_source;
  int num_points = 0;
  // sqrt(λ2/λ1) of the source points' scatter: 0 for collinear points, about 1 for a
  // well-spread cloud. Below ~1e-2 the rotation about the line is poorly determined.
  double spread_ratio = 0.0;
  // RMS of |target − S·source| over the points used, metres.
  double rms_residual_m = 0.0;
};

// Least-squares fit (Umeyama, through Eigen::umeyama) of target ≈ S·source. kSe3 fits rotation
// and translation, kSim3 also a scale, kNone returns the identity. Throws InputError naming
// `context` for fewer than 3 point pairs (SE(3)/Sim(3)), non-finite points, coincident points
// or collinear points (spread_ratio < 1e-6), where the rotation is not determined.
PointAlignment AlignPoints(const std::vector<Eigen::Vector3d>& source,
                           const std::vector<Eigen::Vector3d>& target, AlignmentType type,
                           const std::string& context);

// SE(3) fit with a known vertical: the rotation maps `up_in_source` (e.g. the VO's global
// ground normal n_w, pointing up) onto +z of the target (ENU up) exactly, and only the yaw
// about z and the translation are fitted (closed-form least squares on the horizontal
// components, mean offset vertically). Well-posed for a straight flight, where AlignPoints'
// roll about the track is fixed by noise only. Needs 2 or more points that differ
// horizontally after levelling; InputError naming `context` otherwise. spread_ratio is
// that of AlignPoints, for reference.
PointAlignment AlignPointsWithKnownUp(const std::vector<Eigen::Vector3d>& source,
                                      const std::vector<Eigen::Vector3d>& target,
                                      const Eigen::Vector3d& up_in_source,
                                      const std::string& context);

}  // namespace pavemap
