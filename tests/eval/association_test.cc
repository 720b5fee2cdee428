#include "eval/association.h"

#include <gtest/gtest.h>

#include <cmath>

#include "core/error.h"

namespace pavemap {
namespace {

// Constant velocity and constant yaw rate: SE(3) interpolation (slerp + linear) is exact.
std::vector<StampedPose> Uniform(double t0, double t1, double rate_hz) {
  std::vector<StampedPose> poses;
  for (int k = 0; t0 + k / rate_hz <= t1 + 1e-12; ++k) {
    const double t = t0 + k / rate_hz;
    poses.push_back({t, Rigid3d(Eigen::Quaterniond(Eigen::AngleAxisd(0.2 * t, Eigen::Vector3d::UnitZ())),
                                Eigen::Vector3d(3.0 * t, -1.0 * t, 0.5 * t))});
  }
  return poses;
}

std::string MessageOf(const std::function<void()>& f) {
  try {
    f();
  } catch (const InputError& error) {
    return error.what();
  }
  return "";
}

TEST(AssociationTest, InterpolatesExactlyBetweenEstimatePoses) {
  const std::vector<StampedPose> estimate = Uniform(0.0, 10.0, 30.0);
  std::vector<StampedPose> reference = Uniform(0.05, 9.95, 10.0);  // between frames
  const Association a = AssociateTrajectories(estimate, "est", reference, "ref", 0.25, 0.0);
  ASSERT_EQ(a.samples.size(), reference.size());
  EXPECT_EQ(a.num_outside, 0);
  EXPECT_EQ(a.num_in_gaps, 0);
  EXPECT_EQ(a.num_segments, 1);
  for (size_t k = 0; k < reference.size(); ++k) {
    EXPECT_LT((a.samples[k].estimate.translation - reference[k].pose.translation).norm(), 1e-12);
    EXPECT_LT(RotationAngleBetween(a.samples[k].estimate.rotation, reference[k].pose.rotation),
              1e-9);
  }
}

TEST(AssociationTest, TimeOffsetShiftsTheEstimateClock) {
  std::vector<StampedPose> estimate = Uniform(0.0, 10.0, 30.0);
  const std::vector<StampedPose> reference = Uniform(1.0, 9.0, 10.0);
  for (StampedPose& p : estimate) p.timestamp_s -= 0.4;  // estimate clock runs 0.4 s behind
  const Association a = AssociateTrajectories(estimate, "est", reference, "ref", 0.25, 0.4);
  ASSERT_EQ(a.samples.size(), reference.size());
  for (size_t k = 0; k < reference.size(); ++k) {
    EXPECT_LT((a.samples[k].estimate.translation - reference[k].pose.translation).norm(), 1e-9);
  }
}

TEST(AssociationTest, GapsAreDroppedNotInterpolatedAcross) {
  std::vector<StampedPose> estimate;
  for (const StampedPose& p : Uniform(0.0, 10.0, 30.0)) {
    if (p.timestamp_s < 4.0 || p.timestamp_s > 6.0) estimate.push_back(p);  // 2 s tracking loss
  }
  const std::vector<StampedPose> reference = Uniform(-1.0, 11.0, 10.0);
  const Association a = AssociateTrajectories(estimate, "est", reference, "ref", 0.25, 0.0);
  EXPECT_EQ(a.num_gaps, 1);
  EXPECT_EQ(a.num_segments, 2);
  EXPECT_EQ(a.num_outside, 20);  // [-1, 0) and (10, 11]
  EXPECT_GE(a.num_in_gaps, 19);
  EXPECT_EQ(a.num_reference,
            static_cast<int>(a.samples.size()) + a.num_outside + a.num_in_gaps);
  for (const AssociatedSample& s : a.samples) {
    EXPECT_TRUE(s.timestamp_s <= 4.0 || s.timestamp_s >= 6.0) << s.timestamp_s;
    EXPECT_EQ(s.segment, s.timestamp_s < 5.0 ? 0 : 1);
  }
}

TEST(AssociationTest, NoOverlapNamesBothTimeRanges) {
  const std::string message = MessageOf([] {
    AssociateTrajectories(Uniform(0.0, 10.0, 30.0), "est.tum", Uniform(50.0, 60.0, 10.0),
                          "gps.csv", 0.25, 0.0);
  });
  EXPECT_NE(message.find("no time overlap"), std::string::npos) << message;
  EXPECT_NE(message.find("est.tum"), std::string::npos);
  EXPECT_NE(message.find("gps.csv"), std::string::npos);
  EXPECT_NE(message.find("50.000000"), std::string::npos);
}

TEST(AssociationTest, NaNUnsortedAndEmptyInputAreErrors) {
  std::vector<StampedPose> nan_pose = Uniform(0.0, 10.0, 30.0);
  nan_pose[7].pose.translation.y() = std::nan("");
  const std::string nan_message = MessageOf([&] {
    AssociateTrajectories(nan_pose, "est.tum", Uniform(0.0, 10.0, 10.0), "ref", 0.25, 0.0);
  });
  EXPECT_NE(nan_message.find("pose 8"), std::string::npos) << nan_message;
  EXPECT_NE(nan_message.find("non-finite"), std::string::npos) << nan_message;

  std::vector<StampedPose> unsorted = Uniform(0.0, 10.0, 10.0);
  std::swap(unsorted[3], unsorted[4]);
  const std::string unsorted_message = MessageOf([&] {
    AssociateTrajectories(Uniform(0.0, 10.0, 30.0), "est", unsorted, "gps.csv", 0.25, 0.0);
  });
  EXPECT_NE(unsorted_message.find("gps.csv"), std::string::npos) << unsorted_message;
  EXPECT_NE(unsorted_message.find("increase strictly"), std::string::npos) << unsorted_message;

  EXPECT_THROW(AssociateTrajectories({}, "est", Uniform(0.0, 1.0, 10.0), "ref", 0.25, 0.0),
               InputError);
}

TEST(AssociationTest, ExactTimesNeedNoNeighbours) {
  // A single-pose estimate still matches a reference sample at exactly its time.
  const std::vector<StampedPose> estimate = {Uniform(2.0, 2.0, 1.0)};
  const Association a =
      AssociateTrajectories(estimate, "est", Uniform(0.0, 4.0, 10.0), "ref", 0.25, 0.0);
  ASSERT_EQ(a.samples.size(), 1u);
  EXPECT_NEAR(a.samples[0].timestamp_s, 2.0, 1e-9);
}

}  // namespace
}  // namespace pavemap
