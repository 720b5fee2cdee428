#pragma once

#include <string>
#include <vector>

#include "core/error.h"
#include "core/rigid3d.h"
#include "geo/enu.h"

namespace pavemap {

// What a trajectory is scored against.
struct ReferenceTrajectory {
  // reference_from_sensor per sample. GPS: the antenna position in local ENU with an identity
  // rotation (GPS has no orientation). Ground truth: the full poses.
  std::vector<StampedPose> poses;
  // False for GPS: the RPE, which needs reference orientations, is then not computed.
  bool has_orientation = false;
  // True when the frame is local ENU (x east, y north, z up), so that "horizontal" means the
  // x-y plane. Ground-truth poses of synthetic flights are ENU too; KITTI's are not.
  bool is_enu = false;
  // The ENU origin (GPS references).
  bool has_origin = false;
  GeodeticPoint origin;
  // File it came from, for messages and metrics.json.
  std::string source;
};

// Reads gps.csv (geo's reader; `policy` for bad rows) and converts it to ENU about `origin`
// ([lat, lon, alt]) or, when `origin` is empty, about the first fix. `warnings` gets the
// skipped rows and the log's gaps (GpsGapWarnings).
ReferenceTrajectory LoadGpsReference(const std::string& gps_path,
                                     const std::vector<double>& origin, BadInputPolicy policy,
                                     std::vector<InputWarning>* warnings);

// Reads ground-truth poses: TUM, or KITTI (12 numbers a line) with an optional timestamps
// file. The format is detected from the first data line's column count. `is_enu` says whether
// the poses' frame is ENU (horizontal metrics are then meaningful).
ReferenceTrajectory LoadPoseReference(const std::string& path, const std::string& timestamps_path,
                                      bool is_enu);

// Reads any supported reference: gps.csv (detected by its header), else poses as above.
ReferenceTrajectory LoadReference(const std::string& path, const std::string& timestamps_path,
                                  const std::vector<double>& origin, BadInputPolicy policy,
                                  std::vector<InputWarning>* warnings);

// Reads an estimate trajectory: TUM, or KITTI with an optional timestamps file (detected).
std::vector<StampedPose> LoadTrajectory(const std::string& path,
                                        const std::string& timestamps_path);

}  // namespace pavemap
