// The analytic parts of the synthetic world: GPS error model and round trip, UAV trajectory
// smoothness and ranges, road geometry (radius, camber, kerb).

#include <gtest/gtest.h>

#include <cmath>

#include "geo/enu.h"
#include "synth/gps_simulator.h"
#include "synth/road_scene.h"
#include "synth/uav_trajectory.h"

namespace pavemap {
namespace {

constexpr double kPi = 3.14159265358979323846;

TEST(SynthGps, RoundTripWithoutNoiseIsBelowOneMillimetre) {
  GpsSimOptions options;
  options.bias_horizontal_m = options.bias_vertical_m = 0.0;
  options.noise_horizontal_m = options.noise_vertical_m = 0.0;
  auto antenna = [](double t) { return Eigen::Vector3d(150.0 * std::cos(0.01 * t), 2.3 * t, 3.0 + 0.1 * t); };
  const SimulatedGps gps = SimulateGps(options, 60.0, antenna, 5);
  ASSERT_EQ(gps.fixes.size(), 601u);
  const EnuConverter converter(options.origin());
  double worst = 0.0;
  for (size_t i = 0; i < gps.fixes.size(); ++i) {
    const GpsFix& fix = gps.fixes[i];
    EXPECT_NEAR(fix.timestamp_s, i / 10.0, 1e-12);
    const Eigen::Vector3d enu =
        converter.ToEnu({fix.latitude_deg, fix.longitude_deg, fix.altitude_m});
    worst = std::max(worst, (enu - antenna(fix.timestamp_s)).norm());
  }
  EXPECT_LT(worst, 1e-3);
}

TEST(SynthGps, ErrorStatisticsMatchTheGaussMarkovModel) {
  GpsSimOptions options;  // defaults: 0.7 m / 1.2 m bias, 0.2 m / 0.4 m white noise
  auto antenna = [](double) { return Eigen::Vector3d::Zero(); };
  const SimulatedGps gps = SimulateGps(options, 20000.0, antenna, 9);
  double h2 = 0.0, v2 = 0.0, lag_product = 0.0, lag_norm = 0.0;
  const size_t n = gps.error_enu.size();
  const size_t lag = 300;  // 30 s = tau
  for (size_t i = 0; i < n; ++i) {
    h2 += gps.error_enu[i].head<2>().squaredNorm();
    v2 += gps.error_enu[i].z() * gps.error_enu[i].z();
    if (i + lag < n) {
      lag_product += gps.error_enu[i].x() * gps.error_enu[i + lag].x();
      lag_norm += gps.error_enu[i].x() * gps.error_enu[i].x();
    }
  }
  const double expected_h = std::hypot(0.7, 0.2);
  const double expected_v = std::hypot(1.2, 0.4);
  EXPECT_NEAR(std::sqrt(h2 / n), expected_h, 0.15 * expected_h);
  EXPECT_NEAR(std::sqrt(v2 / n), expected_v, 0.15 * expected_v);
  // Correlation at lag tau: bias share of the variance times exp(-1).
  const double expected_corr = (0.7 * 0.7) / (0.7 * 0.7 + 0.2 * 0.2) * std::exp(-1.0);
  EXPECT_NEAR(lag_product / lag_norm, expected_corr, 0.12);
}

TEST(SynthGps, OutageAndOutliers) {
  GpsSimOptions options;
  options.outage_start_s = 10.0;
  options.outage_duration_s = 5.0;
  options.outlier_probability = 0.05;
  options.outlier_magnitude_m = 10.0;
  auto antenna = [](double) { return Eigen::Vector3d::Zero(); };
  const SimulatedGps gps = SimulateGps(options, 100.0, antenna, 2);
  int outliers = 0;
  for (size_t i = 0; i < gps.fixes.size(); ++i) {
    const double t = gps.fixes[i].timestamp_s;
    EXPECT_FALSE(t >= 10.0 - 1e-9 && t < 15.0 - 1e-9) << t;
    if (gps.is_outlier[i]) {
      ++outliers;
      EXPECT_GT(gps.error_enu[i].head<2>().norm(), 4.0);
    }
  }
  EXPECT_EQ(gps.fixes.size(), 1001u - 50u);
  EXPECT_GT(outliers, 20);
  EXPECT_LT(outliers, 80);
}

TEST(SynthGps, SameSeedSameFixes) {
  GpsSimOptions options;
  auto antenna = [](double t) { return Eigen::Vector3d(t, 0, 0); };
  const SimulatedGps a = SimulateGps(options, 30.0, antenna, 4);
  const SimulatedGps b = SimulateGps(options, 30.0, antenna, 4);
  const SimulatedGps c = SimulateGps(options, 30.0, antenna, 5);
  ASSERT_EQ(a.fixes.size(), b.fixes.size());
  for (size_t i = 0; i < a.fixes.size(); ++i) {
    EXPECT_EQ(a.fixes[i].latitude_deg, b.fixes[i].latitude_deg);
    EXPECT_EQ(a.fixes[i].altitude_m, b.fixes[i].altitude_m);
  }
  EXPECT_NE(a.fixes[5].latitude_deg, c.fixes[5].latitude_deg);
}

class SynthTrajectoryTest : public ::testing::Test {
 protected:
  SynthTrajectoryTest() : scene_(RoadSceneOptions{}, 7, -20.0, 400.0) {}
  RoadScene scene_;
};

TEST_F(SynthTrajectoryTest, SmoothAndWithinTheFlightEnvelope) {
  TrajectoryOptions options;
  const UavTrajectory trajectory(options, scene_, 7);
  const double h = 1e-3;
  double max_tilt_deg = 0.0, min_tilt_deg = 90.0;
  for (double t = 0.0; t <= 120.0; t += 0.25) {
    const UavState s = trajectory.StateAt(t);
    const UavState a = trajectory.StateAt(t - h);
    const UavState b = trajectory.StateAt(t + h);
    // Velocity and acceleration are the derivatives of position and velocity.
    const Eigen::Vector3d v_numeric = (b.position_in_world - a.position_in_world) / (2 * h);
    const Eigen::Vector3d a_numeric = (b.velocity_in_world - a.velocity_in_world) / (2 * h);
    EXPECT_LT((v_numeric - s.velocity_in_world).norm(), 1e-5);
    EXPECT_LT((a_numeric - s.acceleration_in_world).norm(), 1e-4);
    const double speed = s.velocity_in_world.head<2>().norm();
    EXPECT_GT(speed, 1.5);
    EXPECT_LT(speed, 2.6);
    // Height above the road below the camera.
    const RoadCoordinates rc =
        scene_.Coordinates(s.position_in_world.x(), s.position_in_world.y());
    const double height = s.position_in_world.z() - scene_.BaseHeight(rc);
    EXPECT_GT(height, 2.45);
    EXPECT_LT(height, 3.55);
    EXPECT_LT(std::abs(rc.d), 1.1);
    // The optical axis looks down; body tilt 1-5 degrees (drag, acceleration, jitter).
    const Eigen::Vector3d axis = s.world_from_left_camera.rotation * Eigen::Vector3d::UnitZ();
    EXPECT_LT(axis.z(), -0.99);
    const Eigen::Vector3d up = s.world_from_body.rotation * Eigen::Vector3d::UnitZ();
    const double tilt = std::acos(up.z()) * 180.0 / kPi;
    max_tilt_deg = std::max(max_tilt_deg, tilt);
    min_tilt_deg = std::min(min_tilt_deg, tilt);
    // Yaw follows the road within the wander.
    const Eigen::Vector3d forward = s.world_from_body.rotation * Eigen::Vector3d::UnitX();
    const double yaw = std::atan2(forward.y(), forward.x());
    const double road = scene_.HeadingAt(scene_.RoadFromEnu(s.position_in_world.x(),
                                                            s.position_in_world.y()).x());
    EXPECT_LT(std::abs(std::remainder(yaw - road, 2 * kPi)) * 180.0 / kPi, 11.0);
    // Image up (-y of the camera) points forward.
    const Eigen::Vector3d image_up = s.world_from_left_camera.rotation * -Eigen::Vector3d::UnitY();
    EXPECT_GT(image_up.dot(forward), 0.99);
  }
  EXPECT_LT(max_tilt_deg, 6.0);
  EXPECT_GT(max_tilt_deg, 1.0);
}

TEST(SynthScene, CurvatureCamberAndKerb) {
  RoadSceneOptions options;
  options.kerb_fraction = 0.6;
  RoadScene scene(options, 3, 0.0, 500.0);
  // Curvature radius of the centreline >= 60 m.
  for (double x = -50.0; x < 550.0; x += 0.5) {
    const double f1 = scene.CentrelineSlope(x);
    const double f2 = scene.CentrelineCurvatureTerm(x);
    const double radius = std::pow(1.0 + f1 * f1, 1.5) / std::max(std::abs(f2), 1e-12);
    EXPECT_GE(radius, 60.0);
  }
  // Camber: ~2 % fall from the crown to the edge.
  RoadCoordinates crown{100.0, 0.0, 0.0}, edge{100.0, 3.4, 0.0};
  const double fall = scene.CrossHeight(0.0, 0.0) - scene.CrossHeight(3.4, 0.0);
  EXPECT_NEAR(fall / 3.4, 0.02, 0.003);
  // The kerb: a 12 cm step at the kerb line inside a segment.
  ASSERT_FALSE(scene.kerbs().empty());
  const KerbSegment& kerb = scene.kerbs().front();
  const double s = 0.5 * (kerb.s_begin_m + kerb.s_end_m);
  EXPECT_NEAR(scene.KerbHeightAt(s), 0.12, 1e-9);
  const double line = scene.kerb_line_d();
  const double step = scene.CrossHeight(line - 1e-4, 0.12) - scene.CrossHeight(line + 1e-4, 0.12);
  EXPECT_NEAR(step, 0.12, 0.002);
  (void)crown;
  (void)edge;
}

TEST(SynthScene, VerticalProfileScaleZeroWithoutCamberGivesAPlane) {
  RoadSceneOptions options;
  options.cross_slope = 0.0;
  const RoadScene curved(options, 5, 0.0, 400.0);
  options.vertical_profile_scale = 0.0;
  const RoadScene planar(options, 5, 0.0, 400.0);
  double max_curved_second = 0.0;
  for (double x = 0.0; x < 400.0; x += 1.0) {
    // Same random world otherwise: the centreline does not change.
    EXPECT_DOUBLE_EQ(planar.CentrelineY(x), curved.CentrelineY(x));
    EXPECT_NEAR(planar.ProfileSlope(x), options.grade, 1e-12);
    EXPECT_EQ(planar.ProfileSecond(x), 0.0);
    max_curved_second = std::max(max_curved_second, std::abs(curved.ProfileSecond(x)));
    // On the carriageway the base height is grade * (centreline parameter of the foot point).
    const RoadCoordinates rc = planar.Coordinates(planar.EnuFromRoadCoordinates(x, 1.0).x(),
                                                  planar.EnuFromRoadCoordinates(x, 1.0).y());
    const RoadCoordinates rc0 = planar.Coordinates(planar.EnuFromRoadCoordinates(0.0, 1.0).x(),
                                                   planar.EnuFromRoadCoordinates(0.0, 1.0).y());
    EXPECT_NEAR(planar.BaseHeight(rc) - planar.BaseHeight(rc0), options.grade * (rc.foot_x - rc0.foot_x),
                1e-6);
  }
  // The default world does curve vertically (amplitude 0.3-0.8 m over 150-300 m).
  EXPECT_GT(max_curved_second, 1e-4);
  options.vertical_profile_scale = -1.0;
  EXPECT_THROW(options.Check(), std::invalid_argument);
}

TEST(SynthScene, RoadCoordinatesRoundTrip) {
  RoadScene scene(RoadSceneOptions{}, 11, 0.0, 300.0);
  for (double s = 0.0; s < 300.0; s += 17.3) {
    for (double d = -8.0; d <= 8.0; d += 2.7) {
      const Eigen::Vector2d p = scene.EnuFromRoadCoordinates(s, d);
      const RoadCoordinates rc = scene.Coordinates(p.x(), p.y());
      EXPECT_NEAR(rc.s, s, 1e-4);
      EXPECT_NEAR(rc.d, d, 1e-4);
    }
  }
  // Arc length: neighbouring centreline points 1 m apart in s are ~1 m apart in space.
  const Eigen::Vector2d a = scene.EnuFromRoadCoordinates(50.0, 0.0);
  const Eigen::Vector2d b = scene.EnuFromRoadCoordinates(51.0, 0.0);
  EXPECT_NEAR((b - a).norm(), 1.0, 1e-3);
}

}  // namespace
}  // namespace pavemap
