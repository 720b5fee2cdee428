#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <stdexcept>

#include "core/error.h"
#include "io/csv.h"
#include "io/trajectory_io.h"
#include "support/test_support.h"

namespace pavemap {
namespace {

using ::testing::HasSubstr;
using testing::TempDir;
using testing::WriteTextFile;

template <typename F>
std::string ErrorOf(F&& f) {
  try {
    f();
  } catch (const InputError& error) {
    return error.what();
  }
  return "(no error)";
}

TEST(CsvTest, ReadsCellsLinesAndSkipsCommentsAndBlankLines) {
  TempDir dir;
  WriteTextFile(dir.File("t.csv"), "# comment\na, b ,c\r\n\n1,2.5,x\n3,,y\n");
  const CsvTable table = ReadCsv(dir.File("t.csv"));
  ASSERT_EQ(table.num_rows(), 2);
  EXPECT_EQ(table.header(), (std::vector<std::string>{"a", "b", "c"}));
  EXPECT_EQ(table.line(0), 4);
  EXPECT_EQ(table.line(1), 5);
  EXPECT_DOUBLE_EQ(table.GetDouble(0, "b"), 2.5);
  EXPECT_EQ(table.GetString(1, "c"), "y");
  EXPECT_DOUBLE_EQ(table.GetDoubleOr(1, "b", -1.0), -1.0);
  EXPECT_DOUBLE_EQ(table.GetDoubleOr(0, "zz", -2.0), -2.0);
  EXPECT_THAT(ErrorOf([&] { table.GetDouble(0, "c"); }),
              HasSubstr("t.csv:4: column 'c': expected a finite number, got 'x'"));
  EXPECT_THAT(ErrorOf([&] { table.RequireColumns({"a", "d", "e"}); }),
              HasSubstr("t.csv:1: missing column 'd', 'e' (header is 'a,b,c')"));
}

TEST(CsvTest, WriteThenReadRoundTrips) {
  TempDir dir;
  WriteCsv(dir.File("w.csv"), {"name", "value"}, {{"a", "1.5"}, {"b", ""}});
  EXPECT_EQ(testing::ReadTextFile(dir.File("w.csv")), "name,value\na,1.5\nb,\n");
  const CsvTable table = ReadCsv(dir.File("w.csv"));
  ASSERT_EQ(table.num_rows(), 2);
  EXPECT_DOUBLE_EQ(table.GetDouble(0, "value"), 1.5);
  EXPECT_EQ(table.GetString(1, "name"), "b");
  EXPECT_THROW(WriteCsv(dir.File("x.csv"), {"a"}, {{"1,2"}}), std::invalid_argument);
  EXPECT_THROW(WriteCsv(dir.File("x.csv"), {"a", "b"}, {{"1"}}), std::invalid_argument);
  EXPECT_FALSE(std::filesystem::exists(dir.File("x.csv")));
}

TEST(CsvTest, ParseFiniteDouble) {
  double v;
  EXPECT_TRUE(ParseFiniteDouble("1e-3", &v));
  EXPECT_DOUBLE_EQ(v, 1e-3);
  EXPECT_FALSE(ParseFiniteDouble("nan", &v));
  EXPECT_FALSE(ParseFiniteDouble("inf", &v));
  EXPECT_FALSE(ParseFiniteDouble("1.5x", &v));
  EXPECT_FALSE(ParseFiniteDouble("", &v));
}

std::vector<StampedPose> SomePoses() {
  std::vector<StampedPose> poses;
  for (int i = 0; i < 5; ++i) {
    const Eigen::Quaterniond rotation(Eigen::AngleAxisd(0.3 * i, Eigen::Vector3d(1, 2, 3).normalized()));
    poses.push_back({1e9 + 0.05 * i, Rigid3d(rotation, Eigen::Vector3d(i, -2.0 * i, 0.1 * i * i))});
  }
  return poses;
}

TEST(TrajectoryIoTest, TumRoundTripsAtFullPrecision) {
  TempDir dir;
  const std::vector<StampedPose> poses = SomePoses();
  WriteTumTrajectory(dir.File("t.tum"), poses);
  const std::vector<StampedPose> read = ReadTumTrajectory(dir.File("t.tum"));
  ASSERT_EQ(read.size(), poses.size());
  for (size_t i = 0; i < poses.size(); ++i) {
    EXPECT_NEAR(read[i].timestamp_s, poses[i].timestamp_s, 1e-9);
    EXPECT_EQ(read[i].pose.translation, poses[i].pose.translation);
    EXPECT_LT(RotationAngleBetween(read[i].pose.rotation, poses[i].pose.rotation), 1e-12);
  }
}

TEST(TrajectoryIoTest, KittiRoundTripsWithTimestamps) {
  TempDir dir;
  const std::vector<StampedPose> poses = SomePoses();
  WriteKittiTrajectory(dir.File("t.txt"), poses);
  std::string times;
  for (const StampedPose& p : poses) times += std::to_string(p.timestamp_s) + "\n";
  WriteTextFile(dir.File("times.txt"), times);
  const std::vector<StampedPose> read = ReadKittiTrajectory(dir.File("t.txt"), dir.File("times.txt"));
  ASSERT_EQ(read.size(), poses.size());
  for (size_t i = 0; i < poses.size(); ++i) {
    EXPECT_NEAR(read[i].timestamp_s, poses[i].timestamp_s, 1e-6);
    EXPECT_LT((read[i].pose.translation - poses[i].pose.translation).norm(), 1e-10);
    EXPECT_LT(RotationAngleBetween(read[i].pose.rotation, poses[i].pose.rotation), 1e-10);
  }
  const std::vector<StampedPose> no_times = ReadKittiTrajectory(dir.File("t.txt"));
  EXPECT_DOUBLE_EQ(no_times[3].timestamp_s, 3.0);
  WriteTextFile(dir.File("times.txt"), "0\n1\n");
  EXPECT_THAT(ErrorOf([&] { ReadKittiTrajectory(dir.File("t.txt"), dir.File("times.txt")); }),
              HasSubstr("times.txt: has 2 timestamps but"));
}

TEST(TrajectoryIoTest, MalformedFilesNameTheLine) {
  TempDir dir;
  WriteTextFile(dir.File("a.tum"), "# header\n0 0 0 0 0 0 0 1\n1 0 0 0 0 0 0\n");
  EXPECT_THAT(ErrorOf([&] { ReadTumTrajectory(dir.File("a.tum")); }),
              HasSubstr("a.tum:3: expected 8 finite numbers"));
  WriteTextFile(dir.File("a.tum"), "0 0 0 0 0 0 0 1\n0 0 0 0 0 0 0 1\n");
  EXPECT_THAT(ErrorOf([&] { ReadTumTrajectory(dir.File("a.tum")); }),
              HasSubstr("a.tum:2: timestamps must increase strictly"));
  WriteTextFile(dir.File("a.tum"), "0 0 0 0 0 0 0 2\n");
  EXPECT_THAT(ErrorOf([&] { ReadTumTrajectory(dir.File("a.tum")); }),
              HasSubstr("a.tum:1: quaternion is not unit length"));
  WriteTextFile(dir.File("a.tum"), "0 nan 0 0 0 0 0 1\n");
  EXPECT_THAT(ErrorOf([&] { ReadTumTrajectory(dir.File("a.tum")); }), HasSubstr("a.tum:1:"));
  WriteTextFile(dir.File("k.txt"), "1 0 0 0 0 1 0 0 0 0 1\n");
  EXPECT_THAT(ErrorOf([&] { ReadKittiTrajectory(dir.File("k.txt")); }),
              HasSubstr("k.txt:1: expected 12 finite numbers"));
  EXPECT_THAT(ErrorOf([&] { ReadTumTrajectory(dir.File("none.tum")); }),
              HasSubstr("none.tum: cannot open trajectory file"));
}

}  // namespace
}  // namespace pavemap
