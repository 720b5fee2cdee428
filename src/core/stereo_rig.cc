#include "core/stereo_rig.h"

#include <cmath>
#include <stdexcept>

namespace pavemap {
namespace {

void RequirePositive(const char* field, double value) {
  if (!(value > 0.0) || !std::isfinite(value)) {
    throw std::invalid_argument(std::string("field '") + field +
                                "': expected a positive number, got " + std::to_string(value));
  }
}

}  // namespace

void StereoRig::Check() const {
  RequirePositive("image_width", width);
  RequirePositive("image_height", height);
  RequirePositive("fx", fx);
  RequirePositive("fy", fy);
  RequirePositive("baseline_m", baseline_m);
  if (!std::isfinite(cx) || !std::isfinite(cy)) {
    throw std::invalid_argument("fields 'cx'/'cy': expected finite numbers");
  }
  if (!gps_lever_arm_m.allFinite()) {
    throw std::invalid_argument("field 'gps_lever_arm_m': expected three finite numbers");
  }
}

Eigen::Vector3d StereoRig::ProjectStereo(const Eigen::Vector3d& point_in_cam) const {
  const double inverse_depth = 1.0 / point_in_cam.z();
  return Eigen::Vector3d(fx * point_in_cam.x() * inverse_depth + cx,
                         fy * point_in_cam.y() * inverse_depth + cy,
                         fx * (point_in_cam.x() - baseline_m) * inverse_depth + cx);
}

Eigen::Vector3d StereoRig::Backproject(double u, double v, double disparity_px) const {
  const double depth = DepthFromDisparity(disparity_px);
  return Eigen::Vector3d((u - cx) * depth / fx, (v - cy) * depth / fy, depth);
}

}  // namespace pavemap
