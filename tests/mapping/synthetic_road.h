#pragma once

// A synthetic road for the mapping tests: a heightfield in ENU (camber, elliptical
// potholes), a down-looking stereo camera flown along x, and depth maps ray-cast from it
// with disparity noise of a fixed seed.

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cmath>
#include <opencv2/core.hpp>
#include <random>
#include <vector>

#include "core/rigid3d.h"
#include "core/stereo_rig.h"

namespace pavemap {
namespace testing {

struct SyntheticPothole {
  Eigen::Vector2d centre;
  double semi_axis_x_m;
  double semi_axis_y_m;
  double depth_m;  // positive
  double Area() const { return M_PI * semi_axis_x_m * semi_axis_y_m; }
};

struct SyntheticRoad {
  double cross_slope = 0.02;  // camber: h = cross_slope * |y| descending from the crown
  std::vector<SyntheticPothole> potholes;

  // Height of the undamaged road at (x, y).
  double RoadHeight(double /*x*/, double y) const { return -cross_slope * std::abs(y); }
  // Depth below the road of the damage at (x, y) (>= 0): a flat-bottomed bowl whose walls
  // take the outer 30 % of the radius.
  double DamageDepth(double x, double y) const {
    double depth = 0.0;
    for (const SyntheticPothole& p : potholes) {
      const double dx = (x - p.centre.x()) / p.semi_axis_x_m;
      const double dy = (y - p.centre.y()) / p.semi_axis_y_m;
      const double r = std::sqrt(dx * dx + dy * dy);
      if (r >= 1.0) continue;
      const double t = std::min(1.0, (1.0 - r) / 0.3);
      depth = std::max(depth, p.depth_m * t * t * (3.0 - 2.0 * t));
    }
    return depth;
  }
  double Height(double x, double y) const { return RoadHeight(x, y) - DamageDepth(x, y); }
};

inline StereoRig SmallRig() {
  StereoRig rig;
  rig.width = 320;
  rig.height = 240;
  rig.fx = rig.fy = 300.0;
  rig.cx = 159.5;
  rig.cy = 119.5;
  rig.baseline_m = 0.1;
  return rig;
}

// A left camera at `position` (ENU) looking straight down, image x along east, image y
// along south.
inline Rigid3d DownLookingCamera(const Eigen::Vector3d& position, double yaw_rad = 0.0) {
  Eigen::Matrix3d world_from_cam_rotation;
  world_from_cam_rotation << 1, 0, 0, 0, -1, 0, 0, 0, -1;
  const Eigen::Matrix3d yaw = Eigen::AngleAxisd(yaw_rad, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  return Rigid3d(Eigen::Quaterniond(yaw * world_from_cam_rotation), position);
}

// Ray-cast depth (camera z) of the road seen by the camera; disparity noise of
// sigma_px (Gaussian, seeded) is added to fx*b/z before converting back.
inline cv::Mat RenderDepth(const SyntheticRoad& road, const StereoRig& rig,
                           const Rigid3d& world_from_cam, double disparity_sigma_px,
                           unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> noise(0.0, disparity_sigma_px);
  cv::Mat depth(rig.height, rig.width, CV_32FC1, cv::Scalar(0.f));
  const Eigen::Matrix3d rotation = world_from_cam.rotation.toRotationMatrix();
  for (int v = 0; v < rig.height; ++v) {
    for (int u = 0; u < rig.width; ++u) {
      const Eigen::Vector3d ray_cam((u - rig.cx) / rig.fx, (v - rig.cy) / rig.fy, 1.0);
      const Eigen::Vector3d ray = rotation * ray_cam;
      const Eigen::Vector3d& c = world_from_cam.translation;
      double t = (0.0 - c.z()) / ray.z();
      for (int k = 0; k < 15; ++k) {
        const Eigen::Vector3d p = c + t * ray;
        t = (road.Height(p.x(), p.y()) - c.z()) / ray.z();
      }
      const double disparity = rig.fx * rig.baseline_m / t + noise(rng);
      if (disparity > 0.0) depth.at<float>(v, u) = static_cast<float>(rig.fx * rig.baseline_m / disparity);
    }
  }
  return depth;
}

}  // namespace testing
}  // namespace pavemap
