#pragma once

#include <Eigen/Core>
#include <memory>

namespace pavemap {

// A WGS84 point.
struct GeodeticPoint {
  double latitude_deg = 0.0;
  double longitude_deg = 0.0;
  double altitude_m = 0.0;
};

// Local east-north-up coordinates about an origin (GeographicLib::LocalCartesian; the
// GeographicLib header stays in enu.cc).
class EnuConverter {
 public:
  explicit EnuConverter(const GeodeticPoint& origin);
  ~EnuConverter();
  EnuConverter(const EnuConverter& other);
  EnuConverter& operator=(const EnuConverter& other);

  const GeodeticPoint& origin() const { return origin_; }
  Eigen::Vector3d ToEnu(const GeodeticPoint& point) const;
  GeodeticPoint ToGeodetic(const Eigen::Vector3d& point_in_enu) const;

 private:
  struct Impl;
  GeodeticPoint origin_;
  std::unique_ptr<Impl> impl_;
};

}  // namespace pavemap
