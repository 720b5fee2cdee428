#pragma once

#include <string>
#include <vector>

#include "core/rigid3d.h"

namespace pavemap {

// TUM format: "timestamp tx ty tz qx qy qz qw" per line, '#' comments. Poses are whatever the
// file holds (ours: world_from_cam). Throws InputError naming the file and line on a malformed
// row, a non-finite value or a timestamp that does not increase.
std::vector<StampedPose> ReadTumTrajectory(const std::string& path);
// Atomic write, full double precision.
void WriteTumTrajectory(const std::string& path, const std::vector<StampedPose>& poses);

// KITTI format: 12 numbers per line, the row-major 3x4 matrix world_from_cam. Timestamps come
// from a separate file (one per line); without one, the pose index is used as the timestamp.
std::vector<StampedPose> ReadKittiTrajectory(const std::string& path,
                                             const std::string& timestamps_path = "");
void WriteKittiTrajectory(const std::string& path, const std::vector<StampedPose>& poses);

// Reads a one-number-per-line timestamp file (KITTI times.txt).
std::vector<double> ReadTimestamps(const std::string& path);

}  // namespace pavemap
