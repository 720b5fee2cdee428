#include "mapping/damage.h"

#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "geo/enu.h"
#include "support/test_support.h"

namespace pavemap {
namespace {

// A 2 m x 2 m flat patch of points on a 1 cm grid with one rectangular depression.
std::vector<MapPoint> PatchWithDepression(double depth_m, double x0, double x1, double y0, double y1) {
  std::vector<MapPoint> points;
  for (int iy = 0; iy < 200; ++iy) {
    for (int ix = 0; ix < 200; ++ix) {
      MapPoint p;
      const double x = 0.005 + 0.01 * ix, y = 0.005 + 0.01 * iy;
      const bool inside = x > x0 && x < x1 && y > y0 && y < y1;
      p.position_in_map = Eigen::Vector3d(x, y, inside ? -depth_m : 0.0);
      p.height_m = inside ? static_cast<float>(-depth_m) : 0.f;
      p.observations = 5;
      points.push_back(p);
    }
  }
  return points;
}

TEST(DamageTest, OneDepressionIsOneCandidateWithItsAreaAndDepth) {
  DamageOptions options;
  DamageDetector detector(options, Eigen::Matrix3d::Identity());
  detector.Consume(PatchWithDepression(0.04, 0.5, 0.9, 0.6, 0.8));  // 0.4 m x 0.2 m
  const std::vector<DamageCandidate> candidates = detector.Candidates();
  ASSERT_EQ(candidates.size(), 1u);
  const DamageCandidate& c = candidates[0];
  EXPECT_EQ(c.id, 1);
  EXPECT_NEAR(c.area_m2, 0.08, 0.005);
  EXPECT_NEAR(c.max_depth_m, 0.04, 1e-6);
  EXPECT_NEAR(c.mean_depth_m, 0.04, 1e-6);
  EXPECT_NEAR(c.centre_in_map.x(), 0.7, 0.01);
  EXPECT_NEAR(c.centre_in_map.y(), 0.7, 0.01);
  // Hull: the rectangle's corners, counter-clockwise seen from above.
  ASSERT_GE(c.polygon_in_map.size(), 4u);
  double signed_area = 0.0;
  for (size_t i = 0; i < c.polygon_in_map.size(); ++i) {
    const Eigen::Vector3d& a = c.polygon_in_map[i];
    const Eigen::Vector3d& b = c.polygon_in_map[(i + 1) % c.polygon_in_map.size()];
    signed_area += 0.5 * (a.x() * b.y() - b.x() * a.y());
  }
  EXPECT_NEAR(signed_area, 0.08, 0.01);
}

TEST(DamageTest, ShallowAndSmallRegionsAreNotCandidates) {
  DamageOptions options;
  DamageDetector shallow(options, Eigen::Matrix3d::Identity());
  shallow.Consume(PatchWithDepression(0.01, 0.5, 0.9, 0.6, 0.8));  // above the -1.5 cm threshold
  EXPECT_TRUE(shallow.Candidates().empty());
  DamageDetector small(options, Eigen::Matrix3d::Identity());
  small.Consume(PatchWithDepression(0.05, 0.5, 0.56, 0.5, 0.56));  // 36 cm^2 < 200 cm^2
  EXPECT_TRUE(small.Candidates().empty());
  EXPECT_GT(small.num_cells(), 0u);
}

TEST(DamageTest, PointsSeenByTooFewKeyframesAreIgnored) {
  DamageOptions options;
  options.min_observations = 6;
  DamageDetector detector(options, Eigen::Matrix3d::Identity());
  detector.Consume(PatchWithDepression(0.04, 0.5, 0.9, 0.6, 0.8));
  EXPECT_TRUE(detector.Candidates().empty());
}

TEST(DamageTest, TwoSeparateDepressionsAreTwoCandidatesInAStableOrder) {
  DamageDetector detector(DamageOptions{}, Eigen::Matrix3d::Identity());
  std::vector<MapPoint> points = PatchWithDepression(0.03, 0.2, 0.5, 1.2, 1.5);
  const std::vector<MapPoint> second = PatchWithDepression(0.06, 1.2, 1.6, 0.2, 0.4);
  for (size_t i = 0; i < points.size(); ++i) {
    if (second[i].height_m < 0.f) points[i] = second[i];
  }
  detector.Consume(points);
  const std::vector<DamageCandidate> candidates = detector.Candidates();
  ASSERT_EQ(candidates.size(), 2u);
  EXPECT_NEAR(candidates[0].max_depth_m, 0.06, 1e-6);  // lower y comes first
  EXPECT_NEAR(candidates[1].max_depth_m, 0.03, 1e-6);
}

TEST(DamageTest, CsvAndGeoJsonCarryTheCandidates) {
  DamageDetector detector(DamageOptions{}, Eigen::Matrix3d::Identity());
  detector.Consume(PatchWithDepression(0.04, 0.5, 0.9, 0.6, 0.8));
  const std::vector<DamageCandidate> candidates = detector.Candidates();
  const EnuConverter enu(GeodeticPoint{22.3364, 114.2655, 50.0});
  const MapToGeodetic to_geodetic = [&enu](const Eigen::Vector3d& p) { return enu.ToGeodetic(p); };
  testing::TempDir dir;
  WriteDamageCsv(dir.File("damage.csv"), candidates, to_geodetic);
  WriteDamageGeoJson(dir.File("damage.geojson"), candidates, to_geodetic);

  const std::string csv = testing::ReadTextFile(dir.File("damage.csv"));
  EXPECT_EQ(csv.substr(0, csv.find('\n')),
            "id,centre_latitude_deg,centre_longitude_deg,centre_x_m,centre_y_m,centre_z_m,area_m2,"
            "max_depth_m,mean_depth_m,num_points,polygon_wkt");
  EXPECT_NE(csv.find("\n1,22.3364"), std::string::npos) << csv;
  EXPECT_NE(csv.find("POLYGON((114.2655"), std::string::npos) << csv;

  const nlohmann::json geojson = nlohmann::json::parse(testing::ReadTextFile(dir.File("damage.geojson")));
  EXPECT_EQ(geojson["type"], "FeatureCollection");
  ASSERT_EQ(geojson["features"].size(), 1u);
  const nlohmann::json& feature = geojson["features"][0];
  EXPECT_EQ(feature["geometry"]["type"], "Polygon");
  const nlohmann::json& ring = feature["geometry"]["coordinates"][0];
  EXPECT_EQ(ring.front(), ring.back());  // closed ring
  // lon, lat order; 0.7 m east of the origin is ~6.8e-6 degrees of longitude.
  const GeodeticPoint centre = enu.ToGeodetic(candidates[0].centre_in_map);
  EXPECT_NEAR(feature["properties"]["centre_longitude_deg"].get<double>(), centre.longitude_deg, 1e-12);
  EXPECT_NEAR(feature["properties"]["area_m2"].get<double>(), candidates[0].area_m2, 1e-12);
  EXPECT_NEAR(ring[0][0].get<double>(), 114.2655, 1e-4);
  EXPECT_NEAR(ring[0][1].get<double>(), 22.3364, 1e-4);

  // Without a georeference the CSV still works, the GeoJSON cannot.
  WriteDamageCsv(dir.File("local.csv"), candidates, nullptr);
  EXPECT_NE(testing::ReadTextFile(dir.File("local.csv")).find("\n1,,,0.7"), std::string::npos);
  EXPECT_THROW(WriteDamageGeoJson(dir.File("x.geojson"), candidates, nullptr), std::invalid_argument);
}

}  // namespace
}  // namespace pavemap
