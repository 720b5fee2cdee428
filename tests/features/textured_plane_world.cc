#include "features/textured_plane_world.h"

#include <cmath>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <random>

namespace pavemap {
namespace testing {
namespace {

// Multi-scale noise that looks like aggregate asphalt: fine speckle plus coarser blotches.
cv::Mat MakeTexture(int size_px, unsigned seed) {
  cv::RNG rng(seed);
  cv::Mat accumulated(size_px, size_px, CV_32FC1, cv::Scalar(0));
  const double weights[] = {0.55, 0.3, 0.15};
  const int factors[] = {1, 4, 16};
  for (int level = 0; level < 3; ++level) {
    const int n = std::max(4, size_px / factors[level]);
    cv::Mat noise(n, n, CV_32FC1);
    rng.fill(noise, cv::RNG::NORMAL, 0.0, 1.0);
    cv::GaussianBlur(noise, noise, cv::Size(0, 0), 0.8);
    cv::Mat up;
    cv::resize(noise, up, cv::Size(size_px, size_px), 0, 0, cv::INTER_CUBIC);
    cv::Scalar mean;
    cv::Scalar stddev;
    cv::meanStdDev(up, mean, stddev);
    accumulated += weights[level] * (up - mean[0]) / stddev[0];
  }
  cv::Mat texture;
  accumulated.convertTo(texture, CV_8UC1, 40.0, 128.0);
  return texture;
}

}  // namespace

TexturedPlaneWorld::TexturedPlaneWorld(const StereoRig& rig, unsigned seed, double size_m,
                                       double texel_m)
    : rig_(rig), size_m_(size_m), texel_m_(texel_m) {
  texture_ = MakeTexture(static_cast<int>(std::round(size_m / texel_m)), seed);
}

cv::Mat TexturedPlaneWorld::RenderView(const Rigid3d& view_from_scene) const {
  Eigen::Matrix3d camera;
  camera << rig_.fx, 0, rig_.cx, 0, rig_.fy, rig_.cy, 0, 0, 1;
  const Eigen::Matrix3d rotation = view_from_scene.rotation.toRotationMatrix();
  Eigen::Matrix3d plane_to_image;
  plane_to_image.col(0) = rotation.col(0);
  plane_to_image.col(1) = rotation.col(1);
  plane_to_image.col(2) = view_from_scene.translation;
  // Texture pixel (a, b) is the scene point (a·s − size/2, b·s − size/2, 0); pixel centres
  // sit at integer coordinates.
  Eigen::Matrix3d texture_to_plane;
  texture_to_plane << texel_m_, 0, -size_m_ / 2, 0, texel_m_, -size_m_ / 2, 0, 0, 1;
  const Eigen::Matrix3d homography = camera * plane_to_image * texture_to_plane;
  cv::Mat h(3, 3, CV_64FC1);
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) h.at<double>(r, c) = homography(r, c);
  }
  cv::Mat image;
  cv::warpPerspective(texture_, image, h, cv::Size(rig_.width, rig_.height), cv::INTER_LINEAR,
                      cv::BORDER_CONSTANT, cv::Scalar(0));
  return image;
}

void TexturedPlaneWorld::Render(const Rigid3d& cam_from_scene, cv::Mat* left, cv::Mat* right,
                                double noise_sigma, unsigned noise_seed) const {
  *left = RenderView(cam_from_scene);
  Rigid3d right_from_scene = cam_from_scene;
  right_from_scene.translation.x() -= rig_.baseline_m;
  *right = RenderView(right_from_scene);
  if (noise_sigma > 0.0) {
    cv::RNG rng(noise_seed);
    for (cv::Mat* image : {left, right}) {
      cv::Mat noise(image->size(), CV_32FC1);
      rng.fill(noise, cv::RNG::NORMAL, 0.0, noise_sigma);
      cv::Mat value;
      image->convertTo(value, CV_32FC1);
      value += noise;
      value.convertTo(*image, CV_8UC1);
    }
  }
}

cv::Mat TexturedPlaneWorld::TrueDisparity(const Rigid3d& cam_from_scene) const {
  // Plane n·x = c in the camera frame; depth along the ray (x, y, 1): Z = c / (n·ray).
  const Eigen::Vector3d normal = cam_from_scene.rotation * Eigen::Vector3d::UnitZ();
  const double offset = normal.dot(cam_from_scene.translation);
  cv::Mat disparity(rig_.height, rig_.width, CV_32FC1);
  for (int v = 0; v < rig_.height; ++v) {
    for (int u = 0; u < rig_.width; ++u) {
      const Eigen::Vector3d ray((u - rig_.cx) / rig_.fx, (v - rig_.cy) / rig_.fy, 1.0);
      const double depth = offset / normal.dot(ray);
      disparity.at<float>(v, u) = depth > 0 ? static_cast<float>(rig_.DisparityFromDepth(depth)) : 0.f;
    }
  }
  return disparity;
}

Eigen::Vector3d TexturedPlaneWorld::NormalInCam(const Rigid3d& cam_from_scene) {
  return cam_from_scene.rotation * Eigen::Vector3d::UnitZ();
}

Rigid3d NadirCamFromScene(double x, double y, double altitude_m, double roll_deg, double pitch_deg,
                          double yaw_deg) {
  Eigen::Matrix3d scene_from_nadir;
  scene_from_nadir << 1, 0, 0, 0, -1, 0, 0, 0, -1;
  const double d = M_PI / 180.0;
  const Eigen::Matrix3d attitude =
      (Eigen::AngleAxisd(yaw_deg * d, Eigen::Vector3d::UnitZ()) *
       Eigen::AngleAxisd(pitch_deg * d, Eigen::Vector3d::UnitX()) *
       Eigen::AngleAxisd(roll_deg * d, Eigen::Vector3d::UnitY()))
          .toRotationMatrix();
  const Eigen::Matrix3d scene_from_cam = scene_from_nadir * attitude;
  Rigid3d world_from_cam(Eigen::Quaterniond(scene_from_cam), Eigen::Vector3d(x, y, altitude_m));
  return world_from_cam.Inverse();
}

std::vector<Rigid3d> MakeStraightFlight(int num_frames, double altitude_m, double speed_m_s,
                                        double fps, unsigned seed, double wobble_deg) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> phase(0.0, 2 * M_PI);
  const double p1 = phase(rng), p2 = phase(rng), p3 = phase(rng), p4 = phase(rng);
  std::vector<Rigid3d> poses;
  for (int k = 0; k < num_frames; ++k) {
    const double t = k / fps;
    const double y = -2.0 + speed_m_s * t;
    const double x = 0.3 * std::sin(0.7 * t + p1);
    const double h = altitude_m + 0.2 * std::sin(0.5 * t + p2);
    poses.push_back(NadirCamFromScene(x, y, h, wobble_deg * std::sin(1.3 * t + p3),
                                      wobble_deg * std::sin(0.9 * t + p4),
                                      3.0 * wobble_deg * std::sin(0.4 * t + p1)));
  }
  return poses;
}

Rigid3d CamFromFirstCam(const Rigid3d& cam_from_scene, const Rigid3d& first_cam_from_scene) {
  return cam_from_scene * first_cam_from_scene.Inverse();
}

}  // namespace testing
}  // namespace pavemap
