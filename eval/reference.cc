#include "eval/reference.h"

#include <fstream>
#include <sstream>

#include "geo/gps_log.h"
#include "io/trajectory_io.h"

namespace pavemap {
namespace {

// Number of whitespace-separated fields of the first line that is neither blank nor a comment.
int FirstDataLineFieldCount(const std::string& path) {
  std::ifstream in(path);
  if (!in) ThrowInputError(path, "cannot open trajectory file (missing or unreadable)");
  std::string line;
  while (std::getline(in, line)) {
    const size_t first = line.find_first_not_of(" \t\r");
    if (first == std::string::npos || line[first] == '#') continue;
    std::istringstream stream(line);
    int count = 0;
    std::string token;
    while (stream >> token) ++count;
    return count;
  }
  ThrowInputError(path, "contains no poses");
}

bool LooksLikeGpsCsv(const std::string& path) {
  std::ifstream in(path);
  if (!in) ThrowInputError(path, "cannot open reference file (missing or unreadable)");
  std::string line;
  while (std::getline(in, line)) {
    const size_t first = line.find_first_not_of(" \t\r");
    if (first == std::string::npos || line[first] == '#') continue;
    return line.find("latitude_deg") != std::string::npos;
  }
  return false;
}

}  // namespace

ReferenceTrajectory LoadGpsReference(const std::string& gps_path,
                                     const std::vector<double>& origin, BadInputPolicy policy,
                                     std::vector<InputWarning>* warnings) {
  std::vector<InputWarning> local_warnings;
  std::vector<InputWarning>* sink = warnings != nullptr ? warnings : &local_warnings;
  const std::vector<GpsFix> fixes = ReadGpsCsv(gps_path, policy, sink);
  if (fixes.empty()) ThrowInputError(gps_path, "contains no GPS fixes");
  const std::vector<InputWarning> gaps = GpsGapWarnings(gps_path, fixes);
  sink->insert(sink->end(), gaps.begin(), gaps.end());
  ReferenceTrajectory reference;
  reference.source = gps_path;
  reference.is_enu = true;
  reference.has_orientation = false;
  reference.has_origin = true;
  if (origin.empty()) {
    reference.origin = {fixes.front().latitude_deg, fixes.front().longitude_deg,
                        fixes.front().altitude_m};
  } else {
    if (origin.size() != 3) {
      ThrowInputError(gps_path, "ENU origin must be [latitude_deg, longitude_deg, altitude_m]");
    }
    reference.origin = {origin[0], origin[1], origin[2]};
  }
  const EnuConverter converter(reference.origin);
  reference.poses.reserve(fixes.size());
  for (const GpsFix& fix : fixes) {
    const Eigen::Vector3d enu =
        converter.ToEnu({fix.latitude_deg, fix.longitude_deg, fix.altitude_m});
    reference.poses.push_back({fix.timestamp_s, Rigid3d(Eigen::Quaterniond::Identity(), enu)});
  }
  return reference;
}

std::vector<StampedPose> LoadTrajectory(const std::string& path,
                                        const std::string& timestamps_path) {
  const int fields = FirstDataLineFieldCount(path);
  if (fields == 8) {
    if (!timestamps_path.empty()) {
      ThrowInputError(timestamps_path, "a timestamps file only goes with KITTI poses, but " +
                                           path + " is in TUM format (it has its own times)");
    }
    return ReadTumTrajectory(path);
  }
  if (fields == 12) return ReadKittiTrajectory(path, timestamps_path);
  ThrowInputError(path, "first pose line has " + std::to_string(fields) +
                            " numbers; expected 8 (TUM: t tx ty tz qx qy qz qw) or 12 (KITTI "
                            "row-major 3x4)");
}

ReferenceTrajectory LoadPoseReference(const std::string& path, const std::string& timestamps_path,
                                      bool is_enu) {
  ReferenceTrajectory reference;
  reference.poses = LoadTrajectory(path, timestamps_path);
  reference.has_orientation = true;
  reference.is_enu = is_enu;
  reference.source = path;
  return reference;
}

ReferenceTrajectory LoadReference(const std::string& path, const std::string& timestamps_path,
                                  const std::vector<double>& origin, BadInputPolicy policy,
                                  std::vector<InputWarning>* warnings) {
  if (LooksLikeGpsCsv(path)) return LoadGpsReference(path, origin, policy, warnings);
  // Pose files of our own flights (groundtruth/poses.tum) are ENU; KITTI's are not, and a
  // 12-column file is taken as KITTI.
  const bool is_enu = FirstDataLineFieldCount(path) == 8;
  return LoadPoseReference(path, timestamps_path, is_enu);
}

}  // namespace pavemap
