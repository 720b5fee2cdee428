#pragma once

// Renders an exact rectified stereo pair of a textured plane (for the stereo tests and the
// benchmark). The texture is a fixed-seed sum of sinusoids defined on the plane itself, so the
// left and right images sample one continuous surface and the true disparity is known in
// closed form. An optional raised strip (a kerb and the verge behind it) lifts the surface
// along the normal beyond a given camera x.

#include <Eigen/Geometry>
#include <cmath>
#include <limits>
#include <opencv2/core.hpp>
#include <random>
#include <vector>

#include "core/stereo_rig.h"

namespace pavemap {
namespace testing {

struct PlanePair {
  cv::Mat left;            // CV_8UC1
  cv::Mat right;           // CV_8UC1
  cv::Mat true_disparity;  // CV_32F
};

// Points of the plane with camera x > from_x_m are raised by height_m toward the camera (a
// step with a vertical face, which the rays do not see from the left camera's side).
struct RaisedStrip {
  double from_x_m = std::numeric_limits<double>::infinity();
  double height_m = 0.0;
};

// The plane {X : normal . X + distance = 0} in the left-camera frame (normal toward the camera).
inline PlanePair RenderPlanePair(const StereoRig& rig, const Eigen::Vector3d& normal_in_cam,
                                 double distance_m, unsigned seed = 3, double noise_sigma = 1.0,
                                 const RaisedStrip& strip = RaisedStrip()) {
  const Eigen::Vector3d n = normal_in_cam.normalized();
  // Two in-plane axes for texture coordinates.
  const Eigen::Vector3d helper = std::abs(n.x()) < 0.9 ? Eigen::Vector3d::UnitX()
                                                       : Eigen::Vector3d::UnitY();
  const Eigen::Vector3d e0 = n.cross(helper).normalized();
  const Eigen::Vector3d e1 = n.cross(e0);
  struct Wave {
    double kx, ky, phase, amplitude;
  };
  std::mt19937 random(seed);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  std::vector<Wave> waves;
  // Wavelengths of 2.5-25 pixels at this range: texture as fine as asphalt grain.
  const double metres_per_pixel = distance_m / rig.fx;
  for (int i = 0; i < 48; ++i) {
    const double wavelength = metres_per_pixel * (2.5 + 22.5 * unit(random) * unit(random));
    const double angle = 2.0 * M_PI * unit(random);
    const double k = 2.0 * M_PI / wavelength;
    waves.push_back({k * std::cos(angle), k * std::sin(angle), 2.0 * M_PI * unit(random),
                     0.5 + unit(random)});
  }
  double total_amplitude = 0.0;
  for (const Wave& w : waves) total_amplitude += w.amplitude;
  const auto texture = [&](const Eigen::Vector3d& point) {
    const double s = point.dot(e0), t = point.dot(e1);
    double value = 0.0;
    for (const Wave& w : waves) value += w.amplitude * std::sin(w.kx * s + w.ky * t + w.phase);
    return 128.0 + 300.0 * value / total_amplitude;
  };
  std::normal_distribution<double> noise(0.0, noise_sigma);
  PlanePair pair;
  pair.left.create(rig.height, rig.width, CV_8UC1);
  pair.right.create(rig.height, rig.width, CV_8UC1);
  pair.true_disparity.create(rig.height, rig.width, CV_32F);
  for (int camera = 0; camera < 2; ++camera) {
    const Eigen::Vector3d centre(camera == 0 ? 0.0 : rig.baseline_m, 0.0, 0.0);
    cv::Mat& image = camera == 0 ? pair.left : pair.right;
    for (int v = 0; v < rig.height; ++v) {
      for (int u = 0; u < rig.width; ++u) {
        const Eigen::Vector3d ray((u - rig.cx) / rig.fx, (v - rig.cy) / rig.fy, 1.0);
        // n . (centre + s * ray) + distance = 0, or the raised surface's distance - height.
        const double s = -(n.dot(centre) + distance_m) / n.dot(ray);
        Eigen::Vector3d point = centre + s * ray;
        const double s_raised = -(n.dot(centre) + distance_m - strip.height_m) / n.dot(ray);
        const Eigen::Vector3d raised = centre + s_raised * ray;
        if (raised.x() > strip.from_x_m) point = raised;
        image.at<uint8_t>(v, u) = cv::saturate_cast<uint8_t>(texture(point) + noise(random));
        if (camera == 0) {
          pair.true_disparity.at<float>(v, u) = static_cast<float>(rig.DisparityFromDepth(point.z()));
        }
      }
    }
  }
  return pair;
}

// The rig used by the stereo tests: the flight camera of DESIGN.md.
inline StereoRig FlightRig() { return StereoRig(); }

// Unit normal tilted from straight-down-looking by the given angles (degrees) about x and y.
inline Eigen::Vector3d TiltedNormal(double about_x_deg, double about_y_deg) {
  const Eigen::Matrix3d rotation =
      (Eigen::AngleAxisd(about_x_deg * M_PI / 180.0, Eigen::Vector3d::UnitX()) *
       Eigen::AngleAxisd(about_y_deg * M_PI / 180.0, Eigen::Vector3d::UnitY()))
          .toRotationMatrix();
  return rotation * Eigen::Vector3d(0, 0, -1);
}

inline double AngleDeg(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return std::atan2(a.normalized().cross(b.normalized()).norm(),
                    a.normalized().dot(b.normalized())) * 180.0 / M_PI;
}

}  // namespace testing
}  // namespace pavemap
