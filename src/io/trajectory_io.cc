#include "io/trajectory_io.h"

#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>

#include "core/error.h"
#include "io/atomic_write.h"

namespace pavemap {
namespace {

std::ifstream OpenForReading(const std::string& path) {
  std::ifstream in(path);
  if (!in) ThrowInputError(path, "cannot open trajectory file (missing or unreadable)");
  return in;
}

bool IsBlankOrComment(const std::string& line) {
  const size_t first = line.find_first_not_of(" \t\r");
  return first == std::string::npos || line[first] == '#';
}

// Parses exactly `count` whitespace-separated finite numbers.
bool ParseNumbers(const std::string& line, int count, double* values) {
  std::istringstream stream(line);
  for (int i = 0; i < count; ++i) {
    std::string token;
    if (!(stream >> token)) return false;
    char* end = nullptr;
    values[i] = std::strtod(token.c_str(), &end);
    if (end == token.c_str() || *end != '\0' || !std::isfinite(values[i])) return false;
  }
  std::string extra;
  return !(stream >> extra);
}

void CheckIncreasing(const std::string& path, int line_number, double previous, double current) {
  if (current <= previous) {
    ThrowInputError(path, line_number,
                    "timestamps must increase strictly (got " + std::to_string(current) +
                        " after " + std::to_string(previous) + ")");
  }
}

}  // namespace

std::vector<StampedPose> ReadTumTrajectory(const std::string& path) {
  std::ifstream in = OpenForReading(path);
  std::vector<StampedPose> poses;
  std::string line;
  int line_number = 0;
  while (std::getline(in, line)) {
    ++line_number;
    if (IsBlankOrComment(line)) continue;
    double v[8];
    if (!ParseNumbers(line, 8, v)) {
      ThrowInputError(path, line_number,
                      "expected 8 finite numbers 'timestamp tx ty tz qx qy qz qw'");
    }
    const Eigen::Quaterniond rotation(v[7], v[4], v[5], v[6]);
    if (std::abs(rotation.norm() - 1.0) > 1e-3) {
      ThrowInputError(path, line_number, "quaternion is not unit length");
    }
    if (!poses.empty()) CheckIncreasing(path, line_number, poses.back().timestamp_s, v[0]);
    poses.push_back({v[0], Rigid3d(rotation, Eigen::Vector3d(v[1], v[2], v[3]))});
  }
  return poses;
}

void WriteTumTrajectory(const std::string& path, const std::vector<StampedPose>& poses) {
  WriteFileAtomically(path, [&](std::ostream& out) {
    out << "# timestamp tx ty tz qx qy qz qw\n";
    char line[512];
    for (const StampedPose& p : poses) {
      const Eigen::Quaterniond& q = p.pose.rotation;
      const Eigen::Vector3d& t = p.pose.translation;
      std::snprintf(line, sizeof(line), "%.9f %.17g %.17g %.17g %.17g %.17g %.17g %.17g\n",
                    p.timestamp_s, t.x(), t.y(), t.z(), q.x(), q.y(), q.z(), q.w());
      out << line;
    }
  });
}

std::vector<double> ReadTimestamps(const std::string& path) {
  std::ifstream in(path);
  if (!in) ThrowInputError(path, "cannot open timestamp file (missing or unreadable)");
  std::vector<double> timestamps;
  std::string line;
  int line_number = 0;
  while (std::getline(in, line)) {
    ++line_number;
    if (IsBlankOrComment(line)) continue;
    double t;
    if (!ParseNumbers(line, 1, &t)) ThrowInputError(path, line_number, "expected one number");
    if (!timestamps.empty()) CheckIncreasing(path, line_number, timestamps.back(), t);
    timestamps.push_back(t);
  }
  return timestamps;
}

std::vector<StampedPose> ReadKittiTrajectory(const std::string& path,
                                             const std::string& timestamps_path) {
  std::ifstream in = OpenForReading(path);
  std::vector<double> timestamps;
  if (!timestamps_path.empty()) timestamps = ReadTimestamps(timestamps_path);
  std::vector<StampedPose> poses;
  std::string line;
  int line_number = 0;
  while (std::getline(in, line)) {
    ++line_number;
    if (IsBlankOrComment(line)) continue;
    double v[12];
    if (!ParseNumbers(line, 12, v)) {
      ThrowInputError(path, line_number, "expected 12 finite numbers (row-major 3x4 pose)");
    }
    Eigen::Matrix<double, 3, 4> matrix;
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 4; ++c) matrix(r, c) = v[4 * r + c];
    }
    const size_t index = poses.size();
    double timestamp = static_cast<double>(index);
    if (!timestamps.empty()) {
      if (index >= timestamps.size()) {
        ThrowInputError(timestamps_path, "has " + std::to_string(timestamps.size()) +
                                             " timestamps but " + path + " has more poses");
      }
      timestamp = timestamps[index];
    }
    poses.push_back({timestamp, Rigid3d::FromMatrix(matrix)});
  }
  if (!timestamps.empty() && timestamps.size() != poses.size()) {
    ThrowInputError(timestamps_path, "has " + std::to_string(timestamps.size()) +
                                         " timestamps but " + path + " has " +
                                         std::to_string(poses.size()) + " poses");
  }
  return poses;
}

void WriteKittiTrajectory(const std::string& path, const std::vector<StampedPose>& poses) {
  WriteFileAtomically(path, [&](std::ostream& out) {
    char number[64];
    for (const StampedPose& p : poses) {
      const Eigen::Matrix<double, 3, 4> m = p.pose.ToMatrix();
      for (int i = 0; i < 12; ++i) {
        std::snprintf(number, sizeof(number), "%.12e", m(i / 4, i % 4));
        out << number << (i == 11 ? '\n' : ' ');
      }
    }
  });
}

}  // namespace pavemap
