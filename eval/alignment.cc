#include "eval/alignment.h"

#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdio>

#include "core/error.h"

namespace pavemap {

Rigid3d Sim3d::TransformPose(const Rigid3d& source_from_cam) const {
  return Rigid3d(rotation * source_from_cam.rotation, (*this) * source_from_cam.translation);
}

Sim3d Sim3d::Inverse() const {
  Sim3d inverse;
  inverse.scale = 1.0 / scale;
  inverse.rotation = rotation.conjugate();
  inverse.translation = -(inverse.scale * (inverse.rotation * translation));
  return inverse;
}

Eigen::Matrix4d Sim3d::ToMatrix() const {
  Eigen::Matrix4d matrix = Eigen::Matrix4d::Identity();
  matrix.topLeftCorner<3, 3>() = scale * rotation.toRotationMatrix();
  matrix.topRightCorner<3, 1>() = translation;
  return matrix;
}

Sim3d Sim3d::FromRigid3d(const Rigid3d& rigid) {
  Sim3d sim;
  sim.rotation = rigid.rotation;
  sim.translation = rigid.translation;
  return sim;
}

namespace {

// sqrt of the two largest eigenvalues of the scatter of `points` (about their mean).
Eigen::Vector2d SpreadOf(const Eigen::Matrix3Xd& points) {
  const Eigen::Vector3d mean = points.rowwise().mean();
  const Eigen::Matrix3Xd centered = points.colwise() - mean;
  const Eigen::Matrix3d scatter = centered * centered.transpose() / points.cols();
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> solver(scatter,
                                                              Eigen::EigenvaluesOnly);
  const Eigen::Vector3d values = solver.eigenvalues().cwiseMax(0.0);  // ascending
  return Eigen::Vector2d(std::sqrt(values(2)), std::sqrt(values(1)));
}

std::string Format(double value) {
  char text[64];
  std::snprintf(text, sizeof(text), "%.3g", value);
  return text;
}

}  // namespace

PointAlignment AlignPoints(const std::vector<Eigen::Vector3d>& source,
                           const std::vector<Eigen::Vector3d>& target, AlignmentType type,
                           const std::string& context) {
  if (source.size() != target.size()) {
    throw InputError(context + ": alignment needs as many source as target points (" +
                     std::to_string(source.size()) + " vs " + std::to_string(target.size()) +
                     ")");
  }
  const int n = static_cast<int>(source.size());
  PointAlignment result;
  result.num_points = n;
  Eigen::Matrix3Xd src(3, n);
  Eigen::Matrix3Xd dst(3, n);
  for (int i = 0; i < n; ++i) {
    if (!source[i].allFinite() || !target[i].allFinite()) {
      throw InputError(context + ": alignment point pair " + std::to_string(i + 1) +
                       " is not finite (NaN or infinite)");
    }
    src.col(i) = source[i];
    dst.col(i) = target[i];
  }
  if (type != AlignmentType::kNone) {
    if (n < 3) {
      throw InputError(context + ": " + ToString(type) + " alignment needs at least 3 "
                       "associated samples, got " + std::to_string(n) +
                       " (too little time overlap, or align_first_s too short)");
    }
    const Eigen::Vector2d spread = SpreadOf(src);
    const Eigen::Vector2d target_spread = SpreadOf(dst);
    const double scale_of_data = std::max(1.0, src.cwiseAbs().maxCoeff());
    if (spread(0) <= 1e-12 * scale_of_data || target_spread(0) <= 1e-12) {
      throw InputError(context + ": degenerate alignment: the " + std::to_string(n) +
                       " samples are all at one point, so no rotation can be fitted "
                       "(did the estimate or the reference move?)");
    }
    result.spread_ratio = spread(1) / spread(0);
    const double target_ratio = target_spread(1) / target_spread(0);
    if (result.spread_ratio < 1e-6 || target_ratio < 1e-6) {
      throw InputError(context + ": degenerate alignment: the " + std::to_string(n) + " " +
                       (result.spread_ratio < 1e-6 ? "estimate" : "reference") +
                       " samples are collinear (spread ratio " +
                       Format(std::min(result.spread_ratio, target_ratio)) +
                       "), so the rotation about that line is undetermined; use more of the "
                       "flight (align_first_s) or alignment 'none'");
    }
    const Eigen::Matrix4d matrix = Eigen::umeyama(src, dst, type == AlignmentType::kSim3);
    Sim3d& s = result.target_from_source;
    const Eigen::Matrix3d scaled_rotation = matrix.topLeftCorner<3, 3>();
    s.scale = type == AlignmentType::kSim3 ? std::cbrt(scaled_rotation.determinant()) : 1.0;
    if (!(s.scale > 0.0) || !std::isfinite(s.scale)) {
      throw InputError(context + ": degenerate Sim(3) alignment (scale " + Format(s.scale) +
                       ")");
    }
    s.rotation = Eigen::Quaterniond(scaled_rotation / s.scale).normalized();
    s.translation = matrix.topRightCorner<3, 1>();
  } else if (n < 1) {
    throw InputError(context + ": no associated samples to evaluate");
  }
  double sum_squares = 0.0;
  for (int i = 0; i < n; ++i) {
    sum_squares += (target[i] - result.target_from_source * source[i]).squaredNorm();
  }
  result.rms_residual_m = n > 0 ? std::sqrt(sum_squares / n) : 0.0;
  return result;
}

PointAlignment AlignPointsWithKnownUp(const std::vector<Eigen::Vector3d>& source,
                                      const std::vector<Eigen::Vector3d>& target,
                                      const Eigen::Vector3d& up_in_source,
                                      const std::string& context) {
  if (source.size() != target.size()) {
    throw InputError(context + ": alignment needs as many source as target points (" +
                     std::to_string(source.size()) + " vs " + std::to_string(target.size()) +
                     ")");
  }
  if (!up_in_source.allFinite() || up_in_source.norm() < 1e-12) {
    throw InputError(context + ": the up direction for the alignment is not a finite non-zero "
                     "vector");
  }
  const int n = static_cast<int>(source.size());
  if (n < 2) {
    throw InputError(context + ": alignment with a known up direction needs at least 2 "
                     "associated samples, got " + std::to_string(n));
  }
  const Eigen::Quaterniond level =
      Eigen::Quaterniond::FromTwoVectors(up_in_source.normalized(), Eigen::Vector3d::UnitZ());
  Eigen::Vector3d source_mean = Eigen::Vector3d::Zero();
  Eigen::Vector3d target_mean = Eigen::Vector3d::Zero();
  for (int i = 0; i < n; ++i) {
    if (!source[i].allFinite() || !target[i].allFinite()) {
      throw InputError(context + ": alignment point pair " + std::to_string(i + 1) +
                       " is not finite (NaN or infinite)");
    }
    source_mean += level * source[i] / n;
    target_mean += target[i] / n;
  }
  // Yaw maximising Σ <Rz(θ) a_i, b_i> over the centred horizontal components.
  double cos_sum = 0.0;
  double sin_sum = 0.0;
  double spread = 0.0;
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector2d a = (level * source[i] - source_mean).head<2>();
    const Eigen::Vector2d b = (target[i] - target_mean).head<2>();
    cos_sum += a.dot(b);
    sin_sum += a.x() * b.y() - a.y() * b.x();
    spread += a.squaredNorm();
  }
  if (spread <= 1e-18 * n || std::hypot(cos_sum, sin_sum) <= 1e-18 * n) {
    throw InputError(context + ": degenerate alignment: the " + std::to_string(n) +
                     " samples do not move horizontally, so no heading can be fitted");
  }
  const double yaw = std::atan2(sin_sum, cos_sum);
  PointAlignment result;
  result.num_points = n;
  Sim3d& s = result.target_from_source;
  s.rotation = (Eigen::Quaterniond(Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ())) * level)
                   .normalized();
  s.translation = target_mean - s.rotation * (level.conjugate() * source_mean);
  if (n >= 3) {
    Eigen::Matrix3Xd points(3, n);
    for (int i = 0; i < n; ++i) points.col(i) = source[i];
    const Eigen::Vector2d spreads = SpreadOf(points);
    result.spread_ratio = spreads(0) > 0.0 ? spreads(1) / spreads(0) : 0.0;
  }
  double sum_squares = 0.0;
  for (int i = 0; i < n; ++i) sum_squares += (target[i] - s * source[i]).squaredNorm();
  result.rms_residual_m = std::sqrt(sum_squares / n);
  return result;
}

}  // namespace pavemap
