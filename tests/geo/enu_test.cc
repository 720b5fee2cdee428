#include "geo/enu.h"

#include <gtest/gtest.h>

#include <cmath>

namespace pavemap {
namespace {

TEST(EnuTest, OriginIsZeroAndAxesPointEastNorthUp) {
  const EnuConverter enu({48.137, 11.575, 520.0});
  EXPECT_LT(enu.ToEnu({48.137, 11.575, 520.0}).norm(), 1e-9);
  // One arc-second of latitude is about 30.9 m; longitude shrinks with cos(latitude).
  const Eigen::Vector3d north = enu.ToEnu({48.137 + 1.0 / 3600, 11.575, 520.0});
  EXPECT_NEAR(north.y(), 30.88, 0.05);
  EXPECT_NEAR(north.x(), 0.0, 1e-6);
  const Eigen::Vector3d east = enu.ToEnu({48.137, 11.575 + 1.0 / 3600, 520.0});
  EXPECT_NEAR(east.x(), 30.92 * std::cos(48.137 * M_PI / 180.0), 0.05);
  EXPECT_GT(east.x(), 0.0);
  EXPECT_NEAR(enu.ToEnu({48.137, 11.575, 530.0}).z(), 10.0, 1e-6);
}

TEST(EnuTest, RoundTripAndCopies) {
  const EnuConverter enu({-33.86, 151.21, 40.0});
  const EnuConverter copy = enu;
  const Eigen::Vector3d point_in_enu(123.4, -56.7, 8.9);
  const GeodeticPoint geodetic = copy.ToGeodetic(point_in_enu);
  EXPECT_TRUE(enu.ToEnu(geodetic).isApprox(point_in_enu, 1e-9));
  EXPECT_DOUBLE_EQ(copy.origin().latitude_deg, -33.86);
}

}  // namespace
}  // namespace pavemap
