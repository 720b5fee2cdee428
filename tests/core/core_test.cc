#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <nlohmann/json.hpp>

#include "core/error.h"
#include "core/json_fields.h"
#include "core/rigid3d.h"
#include "core/stereo_rig.h"

namespace pavemap {
namespace {

using ::testing::HasSubstr;

Rigid3d SomePose(double angle, const Eigen::Vector3d& axis, const Eigen::Vector3d& t) {
  return Rigid3d(Eigen::Quaterniond(Eigen::AngleAxisd(angle, axis.normalized())), t);
}

TEST(Rigid3dTest, ComposeInverseAndApply) {
  const Rigid3d cam_from_world = SomePose(0.7, {1, 2, 3}, {0.5, -1, 2});
  const Rigid3d world_from_cam = cam_from_world.Inverse();
  const Eigen::Vector3d point_in_world(3, -2, 7);
  EXPECT_TRUE((world_from_cam * (cam_from_world * point_in_world)).isApprox(point_in_world, 1e-12));
  const Rigid3d identity = cam_from_world * world_from_cam;
  EXPECT_LT(identity.translation.norm(), 1e-12);
  EXPECT_LT(RotationAngleBetween(identity.rotation, Eigen::Quaterniond::Identity()), 1e-7);
  const Rigid3d b = SomePose(-0.3, {0, 1, 0}, {1, 1, 1});
  EXPECT_TRUE(((cam_from_world * b) * point_in_world)
                  .isApprox(cam_from_world * (b * point_in_world), 1e-12));
}

TEST(Rigid3dTest, MatrixRoundTripProjectsOntoSo3) {
  const Rigid3d pose = SomePose(1.1, {0.2, -1, 0.4}, {4, 5, 6});
  const Rigid3d back = Rigid3d::FromMatrix(pose.ToMatrix());
  EXPECT_LT(RotationAngleBetween(back.rotation, pose.rotation), 1e-9);
  EXPECT_TRUE(back.translation.isApprox(pose.translation));
  // Six printed digits: not orthonormal, still gives a proper rotation close to the input.
  Eigen::Matrix<double, 3, 4> rounded = pose.ToMatrix();
  for (int i = 0; i < 12; ++i) rounded(i / 4, i % 4) = std::round(rounded(i / 4, i % 4) * 1e5) / 1e5;
  const Rigid3d projected = Rigid3d::FromMatrix(rounded);
  EXPECT_NEAR(projected.rotation.norm(), 1.0, 1e-12);
  EXPECT_LT(RotationAngleBetween(projected.rotation, pose.rotation), 1e-4);
}

TEST(Rigid3dTest, InterpolateSlerpsAndLerps) {
  const Rigid3d a = SomePose(0.0, {0, 0, 1}, {0, 0, 0});
  const Rigid3d b = SomePose(1.0, {0, 0, 1}, {2, 4, 6});
  const Rigid3d mid = Interpolate(a, b, 0.25);
  EXPECT_NEAR(RotationAngleBetween(mid.rotation, a.rotation), 0.25, 1e-12);
  EXPECT_TRUE(mid.translation.isApprox(Eigen::Vector3d(0.5, 1, 1.5)));
  EXPECT_LT(RotationAngleBetween(Interpolate(a, b, 1.0).rotation, b.rotation), 1e-7);
}

TEST(StereoRigTest, ProjectAndBackprojectAreInverse) {
  StereoRig rig;  // the D435i infrared pair
  const Eigen::Vector3d point_in_cam(0.3, -0.2, 4.0);
  const Eigen::Vector3d uvr = rig.ProjectStereo(point_in_cam);
  EXPECT_NEAR(uvr.x() - uvr.z(), rig.DisparityFromDepth(4.0), 1e-12);
  EXPECT_NEAR(uvr.x() - uvr.z(), 425.0 * 0.05 / 4.0, 1e-12);
  EXPECT_TRUE(rig.Backproject(uvr.x(), uvr.y(), uvr.x() - uvr.z()).isApprox(point_in_cam, 1e-12));
  EXPECT_DOUBLE_EQ(rig.DepthFromDisparity(rig.DisparityFromDepth(2.5)), 2.5);
}

TEST(StereoRigTest, CheckNamesTheField) {
  StereoRig rig;
  EXPECT_NO_THROW(rig.Check());
  rig.baseline_m = 0.0;
  try {
    rig.Check();
    FAIL();
  } catch (const std::invalid_argument& error) {
    EXPECT_THAT(error.what(), HasSubstr("field 'baseline_m': expected a positive number"));
  }
  rig = StereoRig{};
  rig.fx = std::nan("");
  EXPECT_THROW(rig.Check(), std::invalid_argument);
  rig = StereoRig{};
  rig.gps_lever_arm_m.x() = INFINITY;
  EXPECT_THROW(rig.Check(), std::invalid_argument);
}

TEST(ErrorTest, MessagesNamePathAndLine) {
  try {
    ThrowInputError("a/b.csv", 12, "expected 3 values");
  } catch (const InputError& error) {
    EXPECT_STREQ(error.what(), "a/b.csv:12: expected 3 values");
  }
  try {
    ThrowInputError("a/b.json", "missing field 'fx'");
  } catch (const InputError& error) {
    EXPECT_STREQ(error.what(), "a/b.json: missing field 'fx'");
  }
  EXPECT_EQ(ParseBadInputPolicy(ToString(BadInputPolicy::kStrict), "x"), BadInputPolicy::kStrict);
  EXPECT_EQ(ParseBadInputPolicy(ToString(BadInputPolicy::kSkip), "x"), BadInputPolicy::kSkip);
  try {
    ParseBadInputPolicy("ignore", "cfg: field 'p'");
    FAIL();
  } catch (const InputError& error) {
    EXPECT_STREQ(error.what(),
                 "cfg: field 'p': unknown bad-input policy 'ignore' (expected 'strict' or 'skip')");
  }
}

TEST(JsonObjectReaderTest, ReadsTypesRejectsUnknownKeys) {
  const nlohmann::json j = nlohmann::json::parse(
      R"({"d": 1.5, "i": 3, "b": true, "s": "x", "v": [1, 2.5], "o": {"k": 1}})");
  JsonObjectReader reader(j, "ctx");
  double d = 0;
  int i = 0;
  bool b = false;
  std::string s;
  std::vector<double> v;
  EXPECT_TRUE(reader.Read("d", &d));
  EXPECT_TRUE(reader.Read("i", &i));
  EXPECT_TRUE(reader.Read("b", &b));
  EXPECT_TRUE(reader.Read("s", &s));
  EXPECT_TRUE(reader.Read("v", &v));
  EXPECT_FALSE(reader.Read("absent", &d));
  EXPECT_EQ(d, 1.5);
  EXPECT_EQ(i, 3);
  EXPECT_TRUE(b);
  EXPECT_EQ(s, "x");
  EXPECT_EQ(v, (std::vector<double>{1, 2.5}));
  try {
    reader.Finish();
    FAIL();
  } catch (const InputError& error) {
    EXPECT_STREQ(error.what(), "ctx: unknown key 'o'");
  }
  ASSERT_NE(reader.Take("o"), nullptr);
  EXPECT_NO_THROW(reader.Finish());
}

TEST(JsonObjectReaderTest, TypeErrorsNameTheField) {
  const nlohmann::json j = nlohmann::json::parse(R"({"n": "1", "i": 1.5, "b": 1, "v": [1, "a"]})");
  JsonObjectReader reader(j, "file.json: section 'x'");
  double d;
  int i;
  bool b;
  std::vector<double> v;
  const auto error_of = [](auto&& f) -> std::string {
    try {
      f();
    } catch (const InputError& e) {
      return e.what();
    }
    return "(no error)";
  };
  EXPECT_EQ(error_of([&] { reader.Read("n", &d); }),
            "file.json: section 'x': field 'n': expected a number");
  EXPECT_EQ(error_of([&] { reader.Read("i", &i); }),
            "file.json: section 'x': field 'i': expected an integer");
  EXPECT_EQ(error_of([&] { reader.Read("b", &b); }),
            "file.json: section 'x': field 'b': expected true or false");
  EXPECT_EQ(error_of([&] { reader.Read("v", &v); }),
            "file.json: section 'x': field 'v': expected an array of numbers");
  EXPECT_EQ(error_of([&] { reader.Require("missing", &d); }),
            "file.json: section 'x': missing field 'missing'");
  EXPECT_EQ(error_of([] { JsonObjectReader(nlohmann::json::array(), "c"); }),
            "c: expected a JSON object, got array");
}

}  // namespace
}  // namespace pavemap
