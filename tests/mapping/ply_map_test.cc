#include "mapping/ply_map.h"

#include <gtest/gtest.h>
#include <pcl/PCLPointCloud2.h>
#include <pcl/io/ply_io.h>

#include <filesystem>
#include <nlohmann/json.hpp>
#include <random>

#include "core/error.h"
#include "support/test_support.h"

namespace pavemap {
namespace {

std::vector<MapPoint> RandomPoints(int n) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> coordinate(-500.0, 500.0);
  std::vector<MapPoint> points(n);
  for (int i = 0; i < n; ++i) {
    MapPoint& p = points[i];
    p.position_in_map = Eigen::Vector3d(coordinate(rng), coordinate(rng), 0.001 * coordinate(rng));
    p.normal_in_map = Eigen::Vector3f(0.1f, -0.2f, 1.f).normalized();
    p.red = static_cast<std::uint8_t>(i % 256);
    p.green = static_cast<std::uint8_t>((3 * i) % 256);
    p.blue = 200;
    p.height_m = -0.001f * (i % 50);
    p.confidence = 0.5f + 0.001f * (i % 100);
    p.observations = 2 + i % 9;
  }
  return points;
}

MapGeoreference Enu() {
  MapGeoreference georeference;
  georeference.georeferenced = true;
  georeference.origin = {22.3364, 114.2655, 50.0};
  return georeference;
}

TEST(PlyMapTest, TiledWriteReadsBackExactly) {
  testing::TempDir dir;
  const std::vector<MapPoint> points = RandomPoints(1000);
  {
    PlyMapWriter writer(dir.File("map.ply"), Enu());
    writer.Consume(std::vector<MapPoint>(points.begin(), points.begin() + 400));
    writer.Consume({});
    writer.Consume(std::vector<MapPoint>(points.begin() + 400, points.end()));
    // Nothing at the destination until Commit.
    EXPECT_FALSE(std::filesystem::exists(dir.File("map.ply")));
    writer.Commit();
  }
  EXPECT_FALSE(std::filesystem::exists(dir.File("map.ply.points.partial")));
  std::vector<std::string> comments;
  const std::vector<MapPoint> read = ReadPlyMap(dir.File("map.ply"), &comments);
  ASSERT_EQ(read.size(), points.size());
  for (size_t i = 0; i < points.size(); ++i) {
    EXPECT_EQ(read[i].position_in_map, points[i].position_in_map);
    EXPECT_EQ(read[i].normal_in_map, points[i].normal_in_map);
    EXPECT_EQ(read[i].red, points[i].red);
    EXPECT_EQ(read[i].green, points[i].green);
    EXPECT_EQ(read[i].height_m, points[i].height_m);
    EXPECT_EQ(read[i].confidence, points[i].confidence);
    EXPECT_EQ(read[i].observations, points[i].observations);
  }
  EXPECT_NE(std::find(comments.begin(), comments.end(), "frame: ENU"), comments.end());
  EXPECT_NE(std::find(comments.begin(), comments.end(), "enu_origin_latitude_deg: 22.3364"),
            comments.end());
  EXPECT_NE(std::find(comments.begin(), comments.end(), "enu_origin_longitude_deg: 114.2655"),
            comments.end());
  EXPECT_NE(std::find(comments.begin(), comments.end(), "enu_origin_altitude_m: 50"), comments.end());
  // Binary size: header + 51 bytes per vertex.
  const std::string text = testing::ReadTextFile(dir.File("map.ply"));
  const size_t body = text.size() - (text.find("end_header\n") + 11);
  EXPECT_EQ(body, 51u * points.size());
}

TEST(PlyMapTest, LoadsInPcl) {
  testing::TempDir dir;
  const std::vector<MapPoint> points = RandomPoints(300);
  WritePlyMap(dir.File("map.ply"), points, Enu());
  pcl::PCLPointCloud2 cloud;
  ASSERT_EQ(pcl::io::loadPLYFile(dir.File("map.ply"), cloud), 0);
  EXPECT_EQ(cloud.width * cloud.height, points.size());
  std::vector<std::string> names;
  for (const pcl::PCLPointField& field : cloud.fields) names.push_back(field.name);
  // PCL's PLY reader renames nx/ny/nz to its normal_x/y/z and packs red/green/blue in rgb.
  const std::vector<std::string> expected = {"x", "y", "z", "rgb", "normal_x", "normal_y",
                                             "normal_z", "scalar_height", "scalar_confidence",
                                             "scalar_observations"};
  for (const std::string& name : expected) {
    EXPECT_NE(std::find(names.begin(), names.end(), name), names.end()) << name;
  }
  // x is a double at offset 0; check values of one point.
  const pcl::PCLPointField* x = nullptr;
  const pcl::PCLPointField* height = nullptr;
  for (const pcl::PCLPointField& field : cloud.fields) {
    if (field.name == "x") x = &field;
    if (field.name == "scalar_height") height = &field;
  }
  ASSERT_NE(x, nullptr);
  ASSERT_NE(height, nullptr);
  EXPECT_EQ(x->datatype, pcl::PCLPointField::FLOAT64);
  for (size_t i : {0u, 17u, 299u}) {
    double x_value;
    float height_value;
    std::memcpy(&x_value, &cloud.data[i * cloud.point_step + x->offset], sizeof(double));
    std::memcpy(&height_value, &cloud.data[i * cloud.point_step + height->offset], sizeof(float));
    EXPECT_EQ(x_value, points[i].position_in_map.x());
    EXPECT_EQ(height_value, points[i].height_m);
  }
}

TEST(PlyMapTest, LoadsInAPlainPythonReader) {
  std::string output;
  if (testing::RunCommand("/usr/bin/python3 -c 'import numpy'", &output) != 0) {
    GTEST_SKIP() << "python3 with numpy is absent";
  }
  testing::TempDir dir;
  const std::vector<MapPoint> points = RandomPoints(250);
  WritePlyMap(dir.File("map.ply"), points, MapGeoreference{});
  ASSERT_EQ(testing::RunCommand(
                "/usr/bin/python3 tests/mapping/plain_ply_reader.py " + dir.File("map.ply"), &output),
            0)
      << output;
  const nlohmann::json result = nlohmann::json::parse(output);
  EXPECT_EQ(result["count"], 250);
  const std::vector<std::string> expected = {"x", "y", "z", "red", "green", "blue", "nx", "ny",
                                             "nz", "scalar_height", "scalar_confidence",
                                             "scalar_observations"};
  EXPECT_EQ(result["properties"].get<std::vector<std::string>>(), expected);
  EXPECT_EQ(result["first"]["x"].get<double>(), points[0].position_in_map.x());
  EXPECT_EQ(result["first"]["red"].get<int>(), points[0].red);
  double sum_z = 0.0, sum_observations = 0.0;
  for (const MapPoint& p : points) {
    sum_z += p.position_in_map.z();
    sum_observations += p.observations;
  }
  EXPECT_NEAR(result["sums"]["z"].get<double>(), sum_z, 1e-9);
  EXPECT_EQ(result["sums"]["scalar_observations"].get<double>(), sum_observations);
  const auto comments = result["comments"].get<std::vector<std::string>>();
  EXPECT_NE(std::find(comments.begin(), comments.end(), "frame: odometry"), comments.end());
}

TEST(PlyMapTest, ReaderRejectsForeignLayoutsNamingTheFile) {
  testing::TempDir dir;
  testing::WriteTextFile(dir.File("bad.ply"),
                         "ply\nformat ascii 1.0\nelement vertex 0\nend_header\n");
  try {
    ReadPlyMap(dir.File("bad.ply"), nullptr);
    FAIL() << "expected an InputError";
  } catch (const InputError& error) {
    EXPECT_NE(std::string(error.what()).find("bad.ply:2"), std::string::npos) << error.what();
  }
  const std::vector<MapPoint> points = RandomPoints(10);
  WritePlyMap(dir.File("cut.ply"), points, MapGeoreference{});
  std::string text = testing::ReadTextFile(dir.File("cut.ply"));
  testing::WriteTextFile(dir.File("cut.ply"), text.substr(0, text.size() - 10));
  EXPECT_THROW(ReadPlyMap(dir.File("cut.ply"), nullptr), InputError);
}

}  // namespace
}  // namespace pavemap
