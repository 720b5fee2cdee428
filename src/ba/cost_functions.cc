#include "ba/cost_functions.h"

namespace pavemap {
namespace internal {
namespace {

// Skew-symmetric matrix [a]× with [a]× b = a × b.
Eigen::Matrix3d Skew(const Eigen::Vector3d& a) {
  Eigen::Matrix3d skew;
  skew << 0.0, -a.z(), a.y(), a.z(), 0.0, -a.x(), -a.y(), a.x(), 0.0;
  return skew;
}

}  // namespace

// Eigen's q * v for a quaternion (u, w) is v + 2 w (u × v) + 2 u × (u × v), exact for a unit
// q; its derivatives, of that formula as written (the ambient 4-vector Ceres hands a cost
// function need not be exactly unit):
//   d/dw = 2 (u × v)
//   d/du = −2 w [v]× + 2 ((u · v) I + u vᵀ − 2 v uᵀ)
//   d/dv = I + 2 w [u]× + 2 [u]× [u]×
void RotatedVectorJacobians(const double* rotation, const Eigen::Vector3d& v,
                            Eigen::Matrix<double, 3, 4>* d_rotation, Eigen::Matrix3d* d_vector) {
  const Eigen::Map<const Eigen::Vector3d> u(rotation);  // x, y, z: Eigen's storage order
  const double w = rotation[3];
  if (d_rotation != nullptr) {
    d_rotation->leftCols<3>() =
        -2.0 * w * Skew(v) + 2.0 * (u.dot(v) * Eigen::Matrix3d::Identity() + u * v.transpose() -
                                    2.0 * v * u.transpose());
    d_rotation->col(3) = 2.0 * u.cross(v);
  }
  if (d_vector != nullptr) {
    const Eigen::Matrix3d skew_u = Skew(u);
    *d_vector = Eigen::Matrix3d::Identity() + 2.0 * w * skew_u + 2.0 * skew_u * skew_u;
  }
}

void ReprojectionModel::Residuals(const Eigen::Vector3d& point_in_cam, double* residuals,
                                  Eigen::Matrix3d* d_point) const {
  const Eigen::Vector3d& m = measurement;
  if (has_right) {
    StereoResidual(intrinsics, m, sqrt_weight, disparity_weight, point_in_cam, residuals);
  } else {
    MonoResidual(intrinsics, Eigen::Vector2d(m.head<2>()), sqrt_weight, point_in_cam, residuals);
    residuals[2] = 0.0;
  }
  if (d_point == nullptr) return;
  // Rows of d residual / d point_in_cam for (X, Y, Z) = point_in_cam.
  const double inv_z = 1.0 / point_in_cam.z();
  const double inv_z2 = inv_z * inv_z;
  const double x = point_in_cam.x(), y = point_in_cam.y();
  const double fx = sqrt_weight * intrinsics.fx, fy = sqrt_weight * intrinsics.fy;
  *d_point << fx * inv_z, 0.0, -fx * x * inv_z2,  //
      0.0, fy * inv_z, -fy * y * inv_z2,          //
      0.0, 0.0, 0.0;
  if (!has_right) return;
  if (disparity_weight > 0.0) {
    d_point->row(2) << 0.0, 0.0,
        -sqrt_weight * disparity_weight * intrinsics.fx * intrinsics.baseline_m * inv_z2;
  } else {
    d_point->row(2) << fx * inv_z, 0.0, -fx * (x - intrinsics.baseline_m) * inv_z2;
  }
}

}  // namespace internal

namespace {

// Copies rows [0, num_residuals) of a 3 × N Jacobian into Ceres' row-major block.
template <int N>
void WriteJacobian(const Eigen::Matrix<double, 3, N>& jacobian, int num_residuals, double* out) {
  for (int r = 0; r < num_residuals; ++r) {
    for (int c = 0; c < N; ++c) out[r * N + c] = jacobian(r, c);
  }
}

}  // namespace

bool AnalyticReprojectionCost::Evaluate(double const* const* parameters, double* residuals,
                                        double** jacobians) const {
  const double* rotation = parameters[0];
  const Eigen::Map<const Eigen::Vector3d> second(parameters[1]);  // translation or centre
  const Eigen::Vector3d point_in_world = layout_ == Layout::kPoseOnly
                                             ? point_in_world_
                                             : Eigen::Map<const Eigen::Vector3d>(parameters[2]);
  const Eigen::Map<const Eigen::Quaterniond> cam_from_world_rotation(rotation);
  // The rotated vector and the camera point as the autodiff functors compute them.
  const Eigen::Vector3d rotated =
      layout_ == Layout::kFromCentre ? Eigen::Vector3d(point_in_world - second) : point_in_world;
  Eigen::Vector3d point_in_cam = cam_from_world_rotation * rotated;
  if (layout_ != Layout::kFromCentre) point_in_cam += second;
  if (!(point_in_cam.z() > 1e-9)) return false;

  double all_residuals[3];  // the model's three rows, of which the first num_residuals()
  Eigen::Matrix3d d_point;
  model_.Residuals(point_in_cam, all_residuals, jacobians != nullptr ? &d_point : nullptr);
  for (int r = 0; r < num_residuals(); ++r) residuals[r] = all_residuals[r];
  if (jacobians == nullptr) return true;
  // d (rotated) / d point is needed for the point's block, and the centre's (kPoseOnly has
  // two blocks only).
  const bool need_vector =
      (layout_ == Layout::kCamFromWorld && jacobians[2] != nullptr) ||
      (layout_ == Layout::kFromCentre && (jacobians[1] != nullptr || jacobians[2] != nullptr));
  Eigen::Matrix<double, 3, 4> d_rotation;
  Eigen::Matrix3d d_vector;
  internal::RotatedVectorJacobians(rotation, rotated,
                                   jacobians[0] != nullptr ? &d_rotation : nullptr,
                                   need_vector ? &d_vector : nullptr);
  const int rows = num_residuals();
  if (jacobians[0] != nullptr) WriteJacobian<4>(d_point * d_rotation, rows, jacobians[0]);
  switch (layout_) {
    case Layout::kCamFromWorld:
      if (jacobians[1] != nullptr) WriteJacobian<3>(d_point, rows, jacobians[1]);
      if (jacobians[2] != nullptr) WriteJacobian<3>(d_point * d_vector, rows, jacobians[2]);
      break;
    case Layout::kPoseOnly:
      if (jacobians[1] != nullptr) WriteJacobian<3>(d_point, rows, jacobians[1]);
      break;
    case Layout::kFromCentre: {
      const Eigen::Matrix3d d_world = d_point * d_vector;
      if (jacobians[1] != nullptr) WriteJacobian<3>(-d_world, rows, jacobians[1]);
      if (jacobians[2] != nullptr) WriteJacobian<3>(d_world, rows, jacobians[2]);
      break;
    }
  }
  return true;
}

}  // namespace pavemap
