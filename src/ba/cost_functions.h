#pragma once

// Ceres cost functions shared by the VO (pose-only tracking, local BA) and the full BA.
//
// Parameter layout (one documented layout for every optimiser, see pose_parameterization.h):
//   rotation     cam_from_world quaternion, 4 doubles in Eigen's storage order [x y z w]
//                (Rigid3d::rotation.coeffs().data()), on ceres::EigenQuaternionManifold;
//   translation  cam_from_world translation, 3 doubles (Rigid3d::translation.data());
//   point        point_in_world, 3 doubles;
//   normal       n_w, the global ground normal in the world frame, 3 doubles on
//                ceres::SphereManifold<3>.
//
// Whitening is explicit: each residual is multiplied by a scalar sqrt_weight, so that the
// squared norm of the residual block is the χ² value (7.815 = 95 % for 3 dof at 1-px sigma).
// For a feature detected at pyramid level `octave` the weight is 1 / scale² with
// scale = scale_factor^octave (ORB-SLAM's inverse level sigma²): use PyramidLevelSqrtWeight.
// The factor λ of the paper's Eq. 7–8 belongs in the loss, not in the residual:
//   problem.AddResidualBlock(GroundNormalCost::Create(n_k),
//                            new ceres::ScaledLoss(new ceres::HuberLoss(delta), lambda,
//                                                  ceres::TAKE_OWNERSHIP),
//                            rotation, normal_in_world);
// gives exactly λ·ρ(|e_k|²).
//
// The functors are templated on the scalar, so they also evaluate plain doubles, e.g. for the
// χ² test:  double r[3]; StereoReprojectionCost(...)(q, t, p, r);
// Their Create functions return the Ceres cost function: the reprojection ones an
// AnalyticReprojectionCost (the functor's residuals with Jacobians written out), the normal
// ones an AutoDiffCostFunction of the functor.

#include <ceres/autodiff_cost_function.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cmath>

#include "core/stereo_rig.h"

namespace pavemap {

// sqrt of the information weight 1 / scale² of a feature at pyramid level `octave`.
inline double PyramidLevelSqrtWeight(int octave, double scale_factor) {
  return 1.0 / std::pow(scale_factor, octave);
}

namespace internal {

// Pinhole intrinsics and baseline of the rectified pair, copied out of the StereoRig so that
// each functor is self-contained (no pointer to shared camera state).
struct StereoIntrinsics {
  explicit StereoIntrinsics(const StereoRig& rig)
      : fx(rig.fx), fy(rig.fy), cx(rig.cx), cy(rig.cy), baseline_m(rig.baseline_m) {}
  const double fx, fy, cx, cy, baseline_m;
};

// point_in_cam = R * point_in_world + t. Returns false for points at or behind the camera
// centre, where the projection is undefined (Ceres then rejects the step).
template <typename T>
bool TransformToCamera(const T* rotation, const T* translation, const T* point_in_world,
                       Eigen::Matrix<T, 3, 1>* point_in_cam) {
  const Eigen::Map<const Eigen::Quaternion<T>> cam_from_world_rotation(rotation);
  const Eigen::Map<const Eigen::Matrix<T, 3, 1>> cam_from_world_translation(translation);
  const Eigen::Map<const Eigen::Matrix<T, 3, 1>> point(point_in_world);
  *point_in_cam = cam_from_world_rotation * point + cam_from_world_translation;
  return (*point_in_cam)(2) > T(1e-9);
}

// (u_l, v, u_r) − measurement, whitened. u_r = fx (X − b) / Z + cx. With disparity_weight
// w > 0 the third residual is w (d − d_measured) instead, d = u_l − u_r: the left position's
// error (the FAST corner's whole-pixel quantisation, ~0.29 level px rms) is common to u_l and
// u_r, so residuals (u_l, v, u_r) with one sigma weight the disparity, measured to ~0.03 px,
// as if its error were sqrt(2) x 0.29 px. w = sigma_u / sigma_d whitens it.
template <typename T>
void StereoResidual(const StereoIntrinsics& k, const Eigen::Vector3d& measurement,
                    double sqrt_weight, double disparity_weight,
                    const Eigen::Matrix<T, 3, 1>& point_in_cam, T* residuals) {
  const T inv_z = T(1.0) / point_in_cam(2);
  residuals[0] = T(sqrt_weight) * (T(k.fx) * point_in_cam(0) * inv_z + T(k.cx) - T(measurement(0)));
  residuals[1] = T(sqrt_weight) * (T(k.fy) * point_in_cam(1) * inv_z + T(k.cy) - T(measurement(1)));
  if (disparity_weight > 0.0) {
    residuals[2] = T(sqrt_weight * disparity_weight) *
                   (T(k.fx * k.baseline_m) * inv_z - T(measurement(0) - measurement(2)));
    return;
  }
  residuals[2] = T(sqrt_weight) * (T(k.fx) * (point_in_cam(0) - T(k.baseline_m)) * inv_z +
                                   T(k.cx) - T(measurement(2)));
}

// (u_l, v) − measurement, whitened.
template <typename T>
void MonoResidual(const StereoIntrinsics& k, const Eigen::Vector2d& measurement,
                  double sqrt_weight, const Eigen::Matrix<T, 3, 1>& point_in_cam, T* residuals) {
  const T inv_z = T(1.0) / point_in_cam(2);
  residuals[0] = T(sqrt_weight) * (T(k.fx) * point_in_cam(0) * inv_z + T(k.cx) - T(measurement(0)));
  residuals[1] = T(sqrt_weight) * (T(k.fy) * point_in_cam(1) * inv_z + T(k.cy) - T(measurement(1)));
}

// d (q * v) / d q (3 × 4, q's ambient coefficients in Eigen's order x, y, z, w) and
// d (q * v) / d v (3 × 3) of Eigen's quaternion-vector product, either may be null.
void RotatedVectorJacobians(const double* rotation, const Eigen::Vector3d& v,
                            Eigen::Matrix<double, 3, 4>* d_rotation, Eigen::Matrix3d* d_vector);

// One reprojection measurement: its whitened residuals (u_l, v, u_r) or (u_l, v, w d), or
// (u_l, v, 0) for a monocular one, as StereoResidual / MonoResidual compute them, and their
// derivatives with respect to point_in_cam (the third row 0 for a monocular one).
struct ReprojectionModel {
  StereoIntrinsics intrinsics;
  Eigen::Vector3d measurement;
  bool has_right = true;
  double sqrt_weight = 1.0;
  double disparity_weight = 0.0;
  void Residuals(const Eigen::Vector3d& point_in_cam, double* residuals,
                 Eigen::Matrix3d* d_point) const;

  static ReprojectionModel Stereo(const StereoRig& rig, const Eigen::Vector3d& measurement,
                                  double sqrt_weight, double disparity_weight) {
    return {StereoIntrinsics(rig), measurement, true, sqrt_weight, disparity_weight};
  }
  static ReprojectionModel Mono(const StereoRig& rig, const Eigen::Vector2d& measurement,
                                double sqrt_weight) {
    return {StereoIntrinsics(rig), Eigen::Vector3d(measurement.x(), measurement.y(), 0.0), false,
            sqrt_weight, 0.0};
  }
};

}  // namespace internal

// The reprojection cost functions' Ceres form (what the Create functions below return): the
// residuals of the functor classes, with their Jacobians written out instead of
// differentiated by Ceres' Jets. The reprojection residuals are the bulk of every problem of
// the VO and the BA, and automatic differentiation of the quaternion rotation was most of
// their evaluation time; the functors stay the definition (the tests check the two agree).
// Layouts: kCamFromWorld (rotation, translation, point), kPoseOnly (rotation, translation;
// the point a constant), kFromCentre (rotation, centre, point; point_in_cam =
// R (point − centre)).
class AnalyticReprojectionCost : public ceres::CostFunction {
 public:
  enum class Layout { kCamFromWorld, kPoseOnly, kFromCentre };
  // `num_residuals` 3, or 2 for a monocular pose-only cost (no padding row).
  AnalyticReprojectionCost(Layout layout, const internal::ReprojectionModel& model,
                           int num_residuals,
                           const Eigen::Vector3d& point_in_world = Eigen::Vector3d::Zero())
      : layout_(layout), model_(model), point_in_world_(point_in_world) {
    set_num_residuals(num_residuals);
    mutable_parameter_block_sizes()->assign(layout == Layout::kPoseOnly ? 2 : 3, 3);
    (*mutable_parameter_block_sizes())[0] = 4;
  }
  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override;

 private:
  const Layout layout_;
  const internal::ReprojectionModel model_;
  const Eigen::Vector3d point_in_world_;  // kPoseOnly
};

// The χ² value (squared whitened residual) of a stereo observation (u_l, v, u_r) of a point at
// point_in_cam (z > 0), or of its (u_l, v) when has_right is false: what the χ² tests of the
// tracker, the local BA and the full BA compare with chi2_stereo / chi2_mono.
inline double ReprojectionChiSquare(const StereoRig& rig, const Eigen::Vector3d& measurement,
                                    bool has_right, const Eigen::Vector3d& point_in_cam,
                                    double sqrt_weight, double disparity_weight) {
  const internal::StereoIntrinsics intrinsics(rig);
  double residuals[3];
  if (has_right) {
    internal::StereoResidual(intrinsics, measurement, sqrt_weight, disparity_weight, point_in_cam,
                             residuals);
    return residuals[0] * residuals[0] + residuals[1] * residuals[1] + residuals[2] * residuals[2];
  }
  internal::MonoResidual(intrinsics, Eigen::Vector2d(measurement.head<2>()), sqrt_weight,
                         point_in_cam, residuals);
  return residuals[0] * residuals[0] + residuals[1] * residuals[1];
}

// Stereo reprojection of a landmark: residual (u_l, v, u_r) or (u_l, v, w d), blocks rotation (4),
// translation (3), point_in_world (3).
class StereoReprojectionCost {
 public:
  // measurement = (u_left, v, u_right) in pixels of the rectified pair.
  // disparity_weight: 0 for the residual (u_l, v, u_r), > 0 for (u_l, v, w d) (StereoResidual).
  StereoReprojectionCost(const StereoRig& rig, const Eigen::Vector3d& measurement,
                         double sqrt_weight = 1.0, double disparity_weight = 0.0)
      : intrinsics_(rig),
        measurement_(measurement),
        sqrt_weight_(sqrt_weight),
        disparity_weight_(disparity_weight) {}

  static ceres::CostFunction* Create(const StereoRig& rig, const Eigen::Vector3d& measurement,
                                     double sqrt_weight = 1.0, double disparity_weight = 0.0) {
    return new AnalyticReprojectionCost(
        AnalyticReprojectionCost::Layout::kCamFromWorld,
        internal::ReprojectionModel::Stereo(rig, measurement, sqrt_weight, disparity_weight), 3);
  }

  template <typename T>
  bool operator()(const T* rotation, const T* translation, const T* point_in_world,
                  T* residuals) const {
    Eigen::Matrix<T, 3, 1> point_in_cam;
    if (!internal::TransformToCamera(rotation, translation, point_in_world, &point_in_cam)) {
      return false;
    }
    internal::StereoResidual(intrinsics_, measurement_, sqrt_weight_, disparity_weight_,
                             point_in_cam, residuals);
    return true;
  }

 private:
  const internal::StereoIntrinsics intrinsics_;
  const Eigen::Vector3d measurement_;
  const double sqrt_weight_;
  const double disparity_weight_;
};

// Same residual with the landmark held constant (tracking, the re-estimation of non-keyframes):
// blocks rotation (4), translation (3).
class StereoReprojectionPoseOnlyCost {
 public:
  StereoReprojectionPoseOnlyCost(const StereoRig& rig, const Eigen::Vector3d& measurement,
                                 const Eigen::Vector3d& point_in_world, double sqrt_weight = 1.0,
                                 double disparity_weight = 0.0)
      : intrinsics_(rig),
        measurement_(measurement),
        point_in_world_(point_in_world),
        sqrt_weight_(sqrt_weight),
        disparity_weight_(disparity_weight) {}

  static ceres::CostFunction* Create(const StereoRig& rig, const Eigen::Vector3d& measurement,
                                     const Eigen::Vector3d& point_in_world,
                                     double sqrt_weight = 1.0, double disparity_weight = 0.0) {
    return new AnalyticReprojectionCost(
        AnalyticReprojectionCost::Layout::kPoseOnly,
        internal::ReprojectionModel::Stereo(rig, measurement, sqrt_weight, disparity_weight), 3,
        point_in_world);
  }

  template <typename T>
  bool operator()(const T* rotation, const T* translation, T* residuals) const {
    const Eigen::Matrix<T, 3, 1> point = point_in_world_.cast<T>();
    Eigen::Matrix<T, 3, 1> point_in_cam;
    if (!internal::TransformToCamera(rotation, translation, point.data(), &point_in_cam)) {
      return false;
    }
    internal::StereoResidual(intrinsics_, measurement_, sqrt_weight_, disparity_weight_,
                             point_in_cam, residuals);
    return true;
  }

 private:
  const internal::StereoIntrinsics intrinsics_;
  const Eigen::Vector3d measurement_;
  const Eigen::Vector3d point_in_world_;
  const double sqrt_weight_;
  const double disparity_weight_;
};

// Monocular reprojection (a feature without a right match): residual (u_l, v, 0), blocks
// rotation (4), translation (3), point_in_world (3). χ² threshold for 2 dof: 5.991.
// The third residual is always zero: it costs nothing and carries no information, but it
// makes every landmark row of a BA three residuals tall, as the stereo ones are. Ceres' Schur
// eliminator has fixed-size kernels only for uniform row/landmark/pose block sizes (here
// 3, 3, 3); one mixed-height row sends the whole problem to the dynamic kernels, which
// allocate per block and took twice the linear-solver time (measured on a 235-keyframe
// flight: 0.097 s against 0.178 s per iteration).
class MonoReprojectionCost {
 public:
  MonoReprojectionCost(const StereoRig& rig, const Eigen::Vector2d& measurement,
                       double sqrt_weight = 1.0)
      : intrinsics_(rig), measurement_(measurement), sqrt_weight_(sqrt_weight) {}

  static ceres::CostFunction* Create(const StereoRig& rig, const Eigen::Vector2d& measurement,
                                     double sqrt_weight = 1.0) {
    return new AnalyticReprojectionCost(AnalyticReprojectionCost::Layout::kCamFromWorld,
                                        internal::ReprojectionModel::Mono(rig, measurement,
                                                                          sqrt_weight),
                                        3);
  }

  template <typename T>
  bool operator()(const T* rotation, const T* translation, const T* point_in_world,
                  T* residuals) const {
    Eigen::Matrix<T, 3, 1> point_in_cam;
    if (!internal::TransformToCamera(rotation, translation, point_in_world, &point_in_cam)) {
      return false;
    }
    internal::MonoResidual(intrinsics_, measurement_, sqrt_weight_, point_in_cam, residuals);
    residuals[2] = T(0.0);
    return true;
  }

 private:
  const internal::StereoIntrinsics intrinsics_;
  const Eigen::Vector2d measurement_;
  const double sqrt_weight_;
};

// Monocular reprojection with the landmark held constant: blocks rotation (4), translation (3).
class MonoReprojectionPoseOnlyCost {
 public:
  MonoReprojectionPoseOnlyCost(const StereoRig& rig, const Eigen::Vector2d& measurement,
                               const Eigen::Vector3d& point_in_world, double sqrt_weight = 1.0)
      : intrinsics_(rig),
        measurement_(measurement),
        point_in_world_(point_in_world),
        sqrt_weight_(sqrt_weight) {}

  static ceres::CostFunction* Create(const StereoRig& rig, const Eigen::Vector2d& measurement,
                                     const Eigen::Vector3d& point_in_world,
                                     double sqrt_weight = 1.0) {
    return new AnalyticReprojectionCost(AnalyticReprojectionCost::Layout::kPoseOnly,
                                        internal::ReprojectionModel::Mono(rig, measurement,
                                                                          sqrt_weight),
                                        2, point_in_world);
  }

  template <typename T>
  bool operator()(const T* rotation, const T* translation, T* residuals) const {
    const Eigen::Matrix<T, 3, 1> point = point_in_world_.cast<T>();
    Eigen::Matrix<T, 3, 1> point_in_cam;
    if (!internal::TransformToCamera(rotation, translation, point.data(), &point_in_cam)) {
      return false;
    }
    internal::MonoResidual(intrinsics_, measurement_, sqrt_weight_, point_in_cam, residuals);
    return true;
  }

 private:
  const internal::StereoIntrinsics intrinsics_;
  const Eigen::Vector2d measurement_;
  const Eigen::Vector3d point_in_world_;
  const double sqrt_weight_;
};

// The stereo (u_l, v, u_r) or monocular (u_l, v, 0, padded as MonoReprojectionCost's)
// reprojection with the pose as its rotation and its camera centre in the world
// (RotationAndCentre of pose_parameterization.h): blocks rotation (4), centre_in_world (3),
// point_in_world (3), point_in_cam = R (point_in_world − centre). The residuals of
// StereoReprojectionCost / MonoReprojectionCost with t = −R centre, but a rotation step
// turns the camera about its own centre instead of about the world origin. With
// cam_from_world's translation a 0.01 rad step of a keyframe 100 m from the origin moves the
// camera by 1 m unless the translation follows, so a solve that re-tilts many keyframes is
// far from linear in that layout (measured on the normal test's joint solve: step quality
// 0.5–0.7 and six iterations, against 0.98–1.0 and four here).
class ReprojectionFromCentreCost {
 public:
  // measurement = (u_left, v, u_right), or (u_left, v) for a monocular observation.
  static ceres::CostFunction* CreateStereo(const StereoRig& rig, const Eigen::Vector3d& measurement,
                                           double sqrt_weight = 1.0,
                                           double disparity_weight = 0.0) {
    return new AnalyticReprojectionCost(
        AnalyticReprojectionCost::Layout::kFromCentre,
        internal::ReprojectionModel::Stereo(rig, measurement, sqrt_weight, disparity_weight), 3);
  }
  static ceres::CostFunction* CreateMono(const StereoRig& rig, const Eigen::Vector2d& measurement,
                                         double sqrt_weight = 1.0) {
    return new AnalyticReprojectionCost(AnalyticReprojectionCost::Layout::kFromCentre,
                                        internal::ReprojectionModel::Mono(rig, measurement,
                                                                          sqrt_weight),
                                        3);
  }

  ReprojectionFromCentreCost(const StereoRig& rig, const Eigen::Vector3d& measurement,
                             bool has_right, double sqrt_weight = 1.0,
                             double disparity_weight = 0.0)
      : intrinsics_(rig),
        measurement_(measurement),
        has_right_(has_right),
        sqrt_weight_(sqrt_weight),
        disparity_weight_(disparity_weight) {}

  template <typename T>
  bool operator()(const T* rotation, const T* centre_in_world, const T* point_in_world,
                  T* residuals) const {
    const Eigen::Map<const Eigen::Quaternion<T>> cam_from_world_rotation(rotation);
    const Eigen::Map<const Eigen::Matrix<T, 3, 1>> centre(centre_in_world);
    const Eigen::Map<const Eigen::Matrix<T, 3, 1>> point(point_in_world);
    const Eigen::Matrix<T, 3, 1> point_in_cam = cam_from_world_rotation * (point - centre);
    if (!(point_in_cam(2) > T(1e-9))) return false;
    if (has_right_) {
      internal::StereoResidual(intrinsics_, measurement_, sqrt_weight_, disparity_weight_,
                               point_in_cam, residuals);
    } else {
      internal::MonoResidual(intrinsics_, Eigen::Vector2d(measurement_.head<2>()), sqrt_weight_,
                             point_in_cam, residuals);
      residuals[2] = T(0.0);
    }
    return true;
  }

 private:
  const internal::StereoIntrinsics intrinsics_;
  const Eigen::Vector3d measurement_;
  const bool has_right_;
  const double sqrt_weight_;
  const double disparity_weight_;
};

// The tangent basis B_k (2×3) of paper Eq. 6 for a measured unit normal: rows
// b0 = n×v/|n×v|, b1 = n×b0/|n×b0|, with v the coordinate axis least aligned with n (so v is
// never parallel to n and the choice is deterministic).
inline Eigen::Matrix<double, 2, 3> TangentBasis(const Eigen::Vector3d& unit_normal) {
  Eigen::Vector3d v = Eigen::Vector3d::Zero();
  int least_aligned = 0;
  unit_normal.cwiseAbs().minCoeff(&least_aligned);
  v(least_aligned) = 1.0;
  const Eigen::Vector3d b0 = unit_normal.cross(v).normalized();
  const Eigen::Vector3d b1 = unit_normal.cross(b0).normalized();
  Eigen::Matrix<double, 2, 3> basis;
  basis.row(0) = b0.transpose();
  basis.row(1) = b1.transpose();
  return basis;
}

// Ground-normal factor of paper Eq. 5: e_k = B_k (R_k n_w/|n_w| − n_k), with n_k the frame's
// measured ground normal (camera frame) and n_w the global normal (world frame). B_k depends
// only on the measurement, so it is computed once here. Blocks rotation (4), normal_in_world (3).
class GroundNormalCost {
 public:
  // `normal_in_cam` need not be unit; it is normalised here.
  explicit GroundNormalCost(const Eigen::Vector3d& normal_in_cam, double sqrt_weight = 1.0)
      : normal_in_cam_(normal_in_cam.normalized()),
        basis_(TangentBasis(normal_in_cam_)),
        sqrt_weight_(sqrt_weight) {}

  static ceres::CostFunction* Create(const Eigen::Vector3d& normal_in_cam,
                                     double sqrt_weight = 1.0) {
    return new ceres::AutoDiffCostFunction<GroundNormalCost, 2, 4, 3>(
        new GroundNormalCost(normal_in_cam, sqrt_weight));
  }

  template <typename T>
  bool operator()(const T* rotation, const T* normal_in_world, T* residuals) const {
    const Eigen::Map<const Eigen::Matrix<T, 3, 1>> n_w(normal_in_world);
    const T norm = n_w.norm();
    if (!(norm > T(1e-12))) return false;
    const Eigen::Matrix<T, 3, 1> unit_normal_in_world = n_w / norm;
    return Residual(rotation, unit_normal_in_world, residuals);
  }

  // The shared part: unit normal in the world frame → residual.
  template <typename T>
  bool Residual(const T* rotation, const Eigen::Matrix<T, 3, 1>& unit_normal_in_world,
                T* residuals) const {
    const Eigen::Map<const Eigen::Quaternion<T>> cam_from_world_rotation(rotation);
    const Eigen::Matrix<T, 3, 1> difference =
        cam_from_world_rotation * unit_normal_in_world - normal_in_cam_.cast<T>();
    const Eigen::Matrix<T, 2, 1> e = basis_.cast<T>() * difference;
    residuals[0] = T(sqrt_weight_) * e(0);
    residuals[1] = T(sqrt_weight_) * e(1);
    return true;
  }

  const Eigen::Matrix<double, 2, 3>& basis() const { return basis_; }

 private:
  const Eigen::Vector3d normal_in_cam_;
  const Eigen::Matrix<double, 2, 3> basis_;
  const double sqrt_weight_;
};

// The ground-normal factor with n_w held constant (tracking after the first Δ keyframes,
// re-estimation of non-keyframes): block rotation (4).
class GroundNormalFixedWorldCost {
 public:
  GroundNormalFixedWorldCost(const Eigen::Vector3d& normal_in_cam,
                             const Eigen::Vector3d& normal_in_world, double sqrt_weight = 1.0)
      : factor_(normal_in_cam, sqrt_weight), unit_normal_in_world_(normal_in_world.normalized()) {}

  static ceres::CostFunction* Create(const Eigen::Vector3d& normal_in_cam,
                                     const Eigen::Vector3d& normal_in_world,
                                     double sqrt_weight = 1.0) {
    return new ceres::AutoDiffCostFunction<GroundNormalFixedWorldCost, 2, 4>(
        new GroundNormalFixedWorldCost(normal_in_cam, normal_in_world, sqrt_weight));
  }

  template <typename T>
  bool operator()(const T* rotation, T* residuals) const {
    const Eigen::Matrix<T, 3, 1> unit_normal_in_world = unit_normal_in_world_.cast<T>();
    return factor_.Residual(rotation, unit_normal_in_world, residuals);
  }

 private:
  const GroundNormalCost factor_;
  const Eigen::Vector3d unit_normal_in_world_;
};

}  // namespace pavemap
