#include "core/rigid3d.h"

#include <algorithm>
#include <cmath>

namespace pavemap {

Rigid3d Rigid3d::Inverse() const {
  const Eigen::Quaterniond inverse_rotation = rotation.conjugate();
  return Rigid3d(inverse_rotation, -(inverse_rotation * translation));
}

Eigen::Matrix<double, 3, 4> Rigid3d::ToMatrix() const {
  Eigen::Matrix<double, 3, 4> matrix;
  matrix.leftCols<3>() = rotation.toRotationMatrix();
  matrix.col(3) = translation;
  return matrix;
}

Rigid3d Rigid3d::FromMatrix(const Eigen::Matrix<double, 3, 4>& matrix) {
  // Project onto SO(3) so that slightly non-orthonormal input (text files with 6 digits)
  // still gives a proper rotation.
  const Eigen::Matrix3d rotation = matrix.leftCols<3>();
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(rotation, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d orthonormal = svd.matrixU() * svd.matrixV().transpose();
  if (orthonormal.determinant() < 0) {
    Eigen::Matrix3d u = svd.matrixU();
    u.col(2) *= -1.0;
    orthonormal = u * svd.matrixV().transpose();
  }
  return Rigid3d(Eigen::Quaterniond(orthonormal), matrix.col(3));
}

Rigid3d Interpolate(const Rigid3d& a, const Rigid3d& b, double t) {
  return Rigid3d(a.rotation.slerp(t, b.rotation),
                 (1.0 - t) * a.translation + t * b.translation);
}

double RotationAngleBetween(const Eigen::Quaterniond& a, const Eigen::Quaterniond& b) {
  const double w = std::abs((a.conjugate() * b).normalized().w());
  return 2.0 * std::acos(std::min(1.0, w));
}

}  // namespace pavemap
