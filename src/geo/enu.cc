#include "geo/enu.h"

#include <GeographicLib/LocalCartesian.hpp>

namespace pavemap {

struct EnuConverter::Impl {
  GeographicLib::LocalCartesian local;
};

EnuConverter::EnuConverter(const GeodeticPoint& origin)
    : origin_(origin), impl_(std::make_unique<Impl>()) {
  impl_->local.Reset(origin.latitude_deg, origin.longitude_deg, origin.altitude_m);
}

EnuConverter::~EnuConverter() = default;

EnuConverter::EnuConverter(const EnuConverter& other)
    : origin_(other.origin_), impl_(std::make_unique<Impl>(*other.impl_)) {}

EnuConverter& EnuConverter::operator=(const EnuConverter& other) {
  origin_ = other.origin_;
  impl_ = std::make_unique<Impl>(*other.impl_);
  return *this;
}

Eigen::Vector3d EnuConverter::ToEnu(const GeodeticPoint& point) const {
  Eigen::Vector3d enu;
  impl_->local.Forward(point.latitude_deg, point.longitude_deg, point.altitude_m, enu.x(), enu.y(),
                       enu.z());
  return enu;
}

GeodeticPoint EnuConverter::ToGeodetic(const Eigen::Vector3d& point_in_enu) const {
  GeodeticPoint point;
  impl_->local.Reverse(point_in_enu.x(), point_in_enu.y(), point_in_enu.z(), point.latitude_deg,
                       point.longitude_deg, point.altitude_m);
  return point;
}

}  // namespace pavemap
