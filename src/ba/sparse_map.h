#pragma once

// The sparse map the VO builds and the full BA refines: every tracked frame (keyframes
// flagged), the landmarks, and the stereo observations linking them. Plain data; algorithms
// keep their scratch state to themselves.

#include <Eigen/Core>
#include <string>
#include <vector>

#include "core/rigid3d.h"
#include "core/stereo_rig.h"

namespace pavemap {

// A stereo observation of a landmark in a frame: (u_left, v, u_right) in pixels of the
// rectified pair, and the pyramid level it was detected at (its weight is 1 / scale²).
struct StereoObservation {
  int frame_id = -1;     // index into SparseMap::frames
  int landmark_id = -1;  // index into SparseMap::landmarks
  Eigen::Vector3d measurement = Eigen::Vector3d::Zero();
  int octave = 0;
  bool has_right = true;  // false: a monocular observation (u_right unknown)
};

// The frame's ground plane measured by the stereo stage (normal n_k in the camera frame,
// pointing toward the camera, and the plane's distance), and whether it may be used.
// `measured` false: nobody measured it yet (the VO without the normal factor measures the
// keyframes' only; `pavemap ba` measures the other frames when its normal factor needs
// them). Such a ground is never valid.
struct FrameGroundNormal {
  Eigen::Vector3d normal_in_cam = Eigen::Vector3d(0, 0, -1);
  double distance_m = 0.0;
  bool valid = false;
  bool measured = true;
};

struct MapFrame {
  int frame_index = -1;  // index in the flight's frame list
  double timestamp_s = 0.0;
  bool is_keyframe = false;
  Rigid3d cam_from_world;
  FrameGroundNormal ground;
};

struct MapLandmark {
  Eigen::Vector3d point_in_world = Eigen::Vector3d::Zero();
  bool valid = true;  // false once culled or rejected as an outlier
};

struct SparseMap {
  StereoRig rig;
  std::vector<MapFrame> frames;  // in time order
  std::vector<MapLandmark> landmarks;
  std::vector<StereoObservation> observations;
  // Global ground normal n_w (unit, world frame), estimated with the first keyframes.
  Eigen::Vector3d normal_in_world = Eigen::Vector3d(0, 0, -1);
};

}  // namespace pavemap
