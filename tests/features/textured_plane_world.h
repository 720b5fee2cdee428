#pragma once

// A synthetic test world: a textured ground plane z = 0 (scene frame, z up) seen by the
// rectified stereo rig, rendered exactly by a homography per camera. Known poses, known
// disparity and known ground normal, fixed seeds.

#include <Eigen/Core>
#include <opencv2/core/mat.hpp>
#include <vector>

#include "core/rigid3d.h"
#include "core/stereo_rig.h"

namespace pavemap {
namespace testing {

class TexturedPlaneWorld {
 public:
  // A square of `size_m` centred on the scene origin, `texel_m` per texture pixel.
  TexturedPlaneWorld(const StereoRig& rig, unsigned seed, double size_m = 10.0,
                     double texel_m = 0.005);

  // Renders the left and right CV_8UC1 images for the left camera's pose cam_from_scene,
  // with Gaussian read noise of `noise_sigma` gray levels (seeded by `noise_seed`).
  void Render(const Rigid3d& cam_from_scene, cv::Mat* left, cv::Mat* right,
              double noise_sigma = 1.0, unsigned noise_seed = 1) const;

  // The true disparity of the left image (CV_32FC1).
  cv::Mat TrueDisparity(const Rigid3d& cam_from_scene) const;

  // Ground normal in the camera frame, pointing toward the camera.
  static Eigen::Vector3d NormalInCam(const Rigid3d& cam_from_scene);

 private:
  cv::Mat RenderView(const Rigid3d& view_from_scene) const;

  StereoRig rig_;
  cv::Mat texture_;
  double size_m_;
  double texel_m_;
};

// A nadir camera (x along scene x, y along −scene y, looking down) at `altitude_m` above the
// scene point (x, y), with extra roll/pitch/yaw in degrees (applied in the camera frame).
Rigid3d NadirCamFromScene(double x, double y, double altitude_m, double roll_deg = 0.0,
                          double pitch_deg = 0.0, double yaw_deg = 0.0);

// A straight flight along scene y at `speed_m_s` and `fps`, altitude and attitude wobbling
// smoothly (seeded); returns cam_from_scene per frame.
std::vector<Rigid3d> MakeStraightFlight(int num_frames, double altitude_m, double speed_m_s,
                                        double fps, unsigned seed, double wobble_deg = 1.0);

// The true pose of frame k in the odometry world frame (= the first camera).
Rigid3d CamFromFirstCam(const Rigid3d& cam_from_scene, const Rigid3d& first_cam_from_scene);

}  // namespace testing
}  // namespace pavemap
