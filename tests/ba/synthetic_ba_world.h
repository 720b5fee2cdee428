#pragma once

// A COLMAP-style synthetic world for BA tests and benchmarks: a stereo camera flying at a
// constant height along world +x over a near-planar road (optionally tilted), looking
// straight down with a small wobble; landmarks on the road surface with millimetre
// roughness; noisy stereo observations at random pyramid levels; per-frame ground normals
// measured with angular noise. `truth` holds the exact map, `map` the perturbed copy a BA
// starts from (frame 0 exact: it is the gauge).

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

#include "ba/sparse_map.h"

namespace pavemap {
namespace testing {

struct SyntheticBaWorldOptions {
  int num_keyframes = 20;
  int frames_between_keyframes = 0;  // non-keyframes (with observations) between keyframes
  double frame_spacing_m = 0.3;      // along the flight between consecutive frames
  double height_m = 3.0;
  double ground_tilt_deg = 0.0;  // road slope about the world y axis
  double landmarks_per_m2 = 12.0;
  double corridor_half_width_m = 3.5;
  double roughness_m = 0.005;   // σ of the surface height around the plane
  double wobble_deg = 2.0;      // σ of the camera's roll/pitch/yaw around looking down
  double pixel_noise = 0.5;     // σ at pyramid level 0, scaled by 1.2^octave
  double normal_noise_deg = 0.2;
  int num_octaves = 4;
  // Perturbation of the starting map.
  double rotation_noise_deg = 0.5;
  double translation_noise_m = 0.03;
  double point_noise_m = 0.03;
  unsigned seed = 1;
};

struct SyntheticBaWorld {
  SparseMap truth;
  SparseMap map;
  Eigen::Vector3d normal_in_world;  // the true road normal (up)
};

inline Eigen::Quaterniond SmallRotation(std::mt19937* rng, double sigma_rad) {
  std::normal_distribution<double> gauss(0.0, sigma_rad);
  const Eigen::Vector3d axis_angle(gauss(*rng), gauss(*rng), gauss(*rng));
  const double angle = axis_angle.norm();
  if (angle < 1e-15) return Eigen::Quaterniond::Identity();
  return Eigen::Quaterniond(Eigen::AngleAxisd(angle, axis_angle / angle));
}

inline SyntheticBaWorld MakeSyntheticBaWorld(const SyntheticBaWorldOptions& options) {
  std::mt19937 rng(options.seed);
  std::normal_distribution<double> gauss(0.0, 1.0);
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  SyntheticBaWorld world;
  SparseMap& truth = world.truth;
  const StereoRig& rig = truth.rig;

  const double tilt = options.ground_tilt_deg * M_PI / 180.0;
  const Eigen::Vector3d up(-std::sin(tilt), 0.0, std::cos(tilt));
  world.normal_in_world = up;
  truth.normal_in_world = up;
  auto ground_height = [&](double x) { return std::tan(tilt) * x; };

  // Looking down, image x toward world −y, image y toward world −x.
  Eigen::Matrix3d world_from_cam_level;
  world_from_cam_level.col(0) = Eigen::Vector3d(0, -1, 0);
  world_from_cam_level.col(1) = Eigen::Vector3d(-1, 0, 0);
  world_from_cam_level.col(2) = Eigen::Vector3d(0, 0, -1);
  const Eigen::Quaterniond level(world_from_cam_level);

  const int num_frames =
      (options.num_keyframes - 1) * (options.frames_between_keyframes + 1) + 1;
  for (int i = 0; i < num_frames; ++i) {
    MapFrame frame;
    frame.frame_index = i;
    frame.timestamp_s = 0.1 * i;
    frame.is_keyframe = i % (options.frames_between_keyframes + 1) == 0;
    const double x = options.frame_spacing_m * i;
    const Eigen::Vector3d center(x, 0.2 * std::sin(0.3 * x), ground_height(x) + options.height_m);
    const Eigen::Quaterniond world_from_cam_rotation =
        SmallRotation(&rng, options.wobble_deg * M_PI / 180.0) * level;
    const Rigid3d world_from_cam(world_from_cam_rotation, center);
    frame.cam_from_world = world_from_cam.Inverse();
    const Eigen::Vector3d normal_in_cam = frame.cam_from_world.rotation * up;
    frame.ground.normal_in_cam =
        (SmallRotation(&rng, options.normal_noise_deg * M_PI / 180.0 / std::sqrt(3.0)) *
         normal_in_cam)
            .normalized();
    frame.ground.distance_m = options.height_m;
    frame.ground.valid = true;
    truth.frames.push_back(frame);
  }

  const double x_min = -3.0;
  const double x_max = options.frame_spacing_m * (num_frames - 1) + 3.0;
  const double area = (x_max - x_min) * 2.0 * options.corridor_half_width_m;
  const int num_landmarks = static_cast<int>(area * options.landmarks_per_m2);
  // Landmarks in increasing x, so each frame only looks at the ones below it.
  std::vector<double> xs(num_landmarks);
  for (double& x : xs) x = x_min + (x_max - x_min) * uniform(rng);
  std::sort(xs.begin(), xs.end());
  for (int i = 0; i < num_landmarks; ++i) {
    const double x = xs[i];
    const double y = options.corridor_half_width_m * (2.0 * uniform(rng) - 1.0);
    // On the tilted plane through the origin, plus roughness along the normal.
    const Eigen::Vector3d on_plane(x, y, ground_height(x));
    truth.landmarks.push_back({on_plane + up * options.roughness_m * gauss(rng), true});
  }

  for (int f = 0; f < num_frames; ++f) {
    const Rigid3d& cam_from_world = truth.frames[f].cam_from_world;
    const double center_x = cam_from_world.Inverse().translation.x();
    const double reach = 2.0 * options.height_m + 2.0;  // beyond the footprint
    const int first = static_cast<int>(
        std::lower_bound(xs.begin(), xs.end(), center_x - reach) - xs.begin());
    const int end = static_cast<int>(
        std::upper_bound(xs.begin(), xs.end(), center_x + reach) - xs.begin());
    for (int l = first; l < end; ++l) {
      const Eigen::Vector3d point_in_cam = cam_from_world * truth.landmarks[l].point_in_world;
      if (point_in_cam.z() < 0.5) continue;
      const Eigen::Vector3d projected = rig.ProjectStereo(point_in_cam);
      const double margin = 5.0;
      if (projected.x() < margin || projected.x() > rig.width - margin ||
          projected.y() < margin || projected.y() > rig.height - margin ||
          projected.z() < margin) {
        continue;
      }
      StereoObservation observation;
      observation.frame_id = f;
      observation.landmark_id = l;
      observation.octave = static_cast<int>(uniform(rng) * options.num_octaves);
      const double sigma = options.pixel_noise * std::pow(1.2, observation.octave);
      observation.measurement =
          projected + sigma * Eigen::Vector3d(gauss(rng), gauss(rng), gauss(rng));
      truth.observations.push_back(observation);
    }
  }

  world.map = truth;
  world.map.normal_in_world = up;
  // Perturb each camera about its own centre (rotating cam_from_world about the world origin
  // would move a camera 200 m down the road by metres).
  for (int f = 1; f < num_frames; ++f) {
    Rigid3d world_from_cam = world.map.frames[f].cam_from_world.Inverse();
    world_from_cam.rotation =
        world_from_cam.rotation *
        SmallRotation(&rng, options.rotation_noise_deg * M_PI / 180.0 / std::sqrt(3.0));
    world_from_cam.translation +=
        options.translation_noise_m / std::sqrt(3.0) * Eigen::Vector3d(gauss(rng), gauss(rng), gauss(rng));
    world.map.frames[f].cam_from_world = world_from_cam.Inverse();
  }
  for (MapLandmark& landmark : world.map.landmarks) {
    landmark.point_in_world +=
        options.point_noise_m / std::sqrt(3.0) * Eigen::Vector3d(gauss(rng), gauss(rng), gauss(rng));
  }
  return world;
}

// A road whose normal bends along the flight (a vertical curve) by -max_deg at the first
// frame to +max_deg at the last, measured exactly: each frame's n_k is turned about the world
// x axis (conjugated by the frame's map rotation).
inline void BendRoadNormals(double max_deg, SparseMap* map) {
  const int n = static_cast<int>(map->frames.size());
  for (int i = 0; i < n; ++i) {
    const double angle = (2.0 * i / (n - 1) - 1.0) * max_deg * M_PI / 180.0;
    MapFrame& frame = map->frames[i];
    frame.ground.normal_in_cam =
        frame.cam_from_world.rotation *
        (Eigen::AngleAxisd(angle, Eigen::Vector3d::UnitX()) *
         (frame.cam_from_world.rotation.inverse() * frame.ground.normal_in_cam));
  }
}

// Roll/pitch error of an estimated cam_from_world against the truth: the angle between the
// true up vector seen from the two cameras (yaw about the up axis does not change it).
inline double TiltErrorRad(const Rigid3d& estimate, const Rigid3d& truth,
                           const Eigen::Vector3d& up) {
  const Eigen::Vector3d a = estimate.rotation * up;
  const Eigen::Vector3d b = truth.rotation * up;
  return std::atan2(a.cross(b).norm(), a.dot(b));
}

// Camera centre distance.
inline double CenterError(const Rigid3d& estimate, const Rigid3d& truth) {
  return (estimate.Inverse().translation - truth.Inverse().translation).norm();
}

}  // namespace testing
}  // namespace pavemap
