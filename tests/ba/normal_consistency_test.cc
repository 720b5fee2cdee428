#include "ba/normal_consistency.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <vector>

#include "synthetic_ba_world.h"

namespace pavemap {
namespace {

using testing::MakeSyntheticBaWorld;
using testing::SyntheticBaWorld;
using testing::SyntheticBaWorldOptions;

// 60 keyframes over a plane; n_k with white noise (0.2° total, 0.115° per tangent component)
// and 0.5 px of pixel noise at level 0. The map starts perturbed: the test finds the
// image-only optimum itself.
SyntheticBaWorldOptions PlanarWorld() {
  SyntheticBaWorldOptions options;
  options.num_keyframes = 60;
  return options;
}

TEST(NormalConsistency, PlaneWithWhiteNormalNoiseScoresAboutOne) {
  const SyntheticBaWorld world = MakeSyntheticBaWorld(PlanarWorld());
  const NormalConsistency result = TestNormalConsistency(world.map, {});
  ASSERT_TRUE(result.valid);
  EXPECT_EQ(result.num_segments, 1);
  EXPECT_EQ(result.num_keyframes, 60);
  EXPECT_EQ(result.dof, 118);
  // The whitening recovers the simulated noise.
  EXPECT_NEAR(result.sigma_px, 0.5, 0.05);
  EXPECT_NEAR(result.measured_sigma_normal_deg, 0.2 / std::sqrt(3.0), 0.03);
  // χ²(118) / 118 has a standard deviation of 0.13.
  EXPECT_GT(result.chi2_per_dof, 0.6);
  EXPECT_LT(result.chi2_per_dof, 1.5);
  EXPECT_GT(result.reprojection_increase, 0.0);
  EXPECT_GT(result.normal_remaining, 0.0);
}

TEST(NormalConsistency, RoadBendingAwayFromOneNormalScoresHigh) {
  // ±1° along the flight: 0.58° RMS about the mean normal in one component, against
  // 0.115° of noise, so χ² / dof would be 1 + 0.58² / 0.115² / 2 ≈ 13.6 if the images fixed
  // every tilt exactly; over these 18 m they leave the attitudes room to take some of the
  // bend (the P0 term), and 7.2 is measured.
  SyntheticBaWorld world = MakeSyntheticBaWorld(PlanarWorld());
  testing::BendRoadNormals(1.0, &world.map);
  const NormalConsistency result = TestNormalConsistency(world.map, {});
  ASSERT_TRUE(result.valid);
  EXPECT_GT(result.chi2_per_dof, 5.0);
  EXPECT_LT(result.chi2_per_dof, 13.6);
  // The frame-to-frame differences still measure the white noise (the bend's step is 0.03°).
  EXPECT_NEAR(result.measured_sigma_normal_deg, 0.2 / std::sqrt(3.0), 0.03);
  // The default threshold of the BA (BaOptions::normal_test_max_chi2_per_dof) lies between.
  const SyntheticBaWorld plane = MakeSyntheticBaWorld(PlanarWorld());
  EXPECT_LT(TestNormalConsistency(plane.map, {}).chi2_per_dof, 3.0);
  EXPECT_GT(result.chi2_per_dof, 3.0);
}

TEST(NormalConsistency, SegmentsAddTheirDegreesOfFreedom) {
  const SyntheticBaWorld world = MakeSyntheticBaWorld(PlanarWorld());
  NormalConsistencyOptions options;
  options.segment_keyframes = 20;
  const NormalConsistency three = TestNormalConsistency(world.map, options);
  EXPECT_EQ(three.num_segments, 3);
  EXPECT_EQ(three.num_keyframes, 60);
  EXPECT_EQ(three.dof, 3 * (2 * 20 - 2));
  EXPECT_GT(three.chi2_per_dof, 0.6);
  EXPECT_LT(three.chi2_per_dof, 1.5);
  // 25 + 25 + 10: the short remainder joins the segment before it.
  options.segment_keyframes = 25;
  const NormalConsistency two = TestNormalConsistency(world.map, options);
  EXPECT_EQ(two.num_segments, 2);
  EXPECT_EQ(two.dof, (2 * 25 - 2) + (2 * 35 - 2));
}

TEST(NormalConsistency, LeastReachableCostExtrapolatesShrinkingDecreases) {
  // Decreases shrinking by 0.5: 1 + 0.5 + 0.25 + ... is left after a decrease of 2, and ten
  // times it is taken off.
  EXPECT_DOUBLE_EQ(internal::LeastReachableCost({8.0, 4.0, 2.0}, 100.0), 100.0 - 10.0 * 2.0);
  // The larger of the last two ratios counts (0.25 and 0.5 here: 0.5).
  EXPECT_DOUBLE_EQ(internal::LeastReachableCost({16.0, 8.0, 2.0}, 50.0),
                   50.0 - 10.0 * 2.0 * 0.5 / 0.5);
  // Nothing is said before three decreases, or while they do not shrink clearly.
  const double nothing = -std::numeric_limits<double>::infinity();
  EXPECT_EQ(internal::LeastReachableCost({8.0, 4.0}, 100.0), nothing);
  EXPECT_EQ(internal::LeastReachableCost({1.0, 2.0, 1.0}, 100.0), nothing);
  EXPECT_EQ(internal::LeastReachableCost({4.0, 3.8, 3.6}, 100.0), nothing);
  EXPECT_EQ(internal::LeastReachableCost({0.0, 1.0, 0.5}, 100.0), nothing);
  // A real geometric tail (ratio 0.6, as the curved benchmark flights' joint solves): from
  // any of its iterates, the bound lies below the cost the tail ends at.
  std::vector<double> decreases;
  double cost = 100.0;
  double decrease = 4.0;
  for (int i = 0; i < 40; ++i, decrease *= 0.6) {
    decreases.push_back(decrease);
    cost -= decrease;
  }
  const double final_cost = cost;
  decreases.clear();
  cost = 100.0;
  decrease = 4.0;
  for (int i = 0; i < 10; ++i, decrease *= 0.6) {
    decreases.push_back(decrease);
    cost -= decrease;
    EXPECT_LT(internal::LeastReachableCost(decreases, cost), final_cost);
  }
}

TEST(NormalConsistency, TheDecisionLimitLeavesAConvergedTestAlone) {
  // The synthetic worlds' joint solves converge in two steps per segment, before anything
  // can be extrapolated: with the limit, the same χ² and iterations, plane or bent road.
  NormalConsistencyOptions options;
  options.segment_keyframes = 20;
  for (const double bend_deg : {0.0, 5.0}) {
    SyntheticBaWorld world = MakeSyntheticBaWorld(PlanarWorld());
    if (bend_deg > 0.0) testing::BendRoadNormals(bend_deg, &world.map);
    options.decide_above_chi2_per_dof = 0.0;
    const NormalConsistency converged = TestNormalConsistency(world.map, options);
    options.decide_above_chi2_per_dof = 3.0;
    const NormalConsistency decided = TestNormalConsistency(world.map, options);
    EXPECT_FALSE(decided.decided_early);
    EXPECT_EQ(decided.num_segments, 3);
    EXPECT_EQ(decided.segments_in_map, 3);
    EXPECT_EQ(decided.chi2, converged.chi2);
    EXPECT_EQ(decided.joint_iterations, converged.joint_iterations);
    EXPECT_EQ(converged.chi2_per_dof > 3.0, bend_deg > 0.0);
  }
}

TEST(NormalConsistency, TooFewKeyframesAreNoTest) {
  SyntheticBaWorldOptions options;
  options.num_keyframes = 8;
  const SyntheticBaWorld world = MakeSyntheticBaWorld(options);
  const NormalConsistency result = TestNormalConsistency(world.map, {});
  EXPECT_FALSE(result.valid);
  EXPECT_EQ(result.num_segments, 0);
}

TEST(NormalConsistency, TheMapIsNotModified) {
  const SyntheticBaWorld world = MakeSyntheticBaWorld(PlanarWorld());
  const SparseMap before = world.map;
  TestNormalConsistency(world.map, {});
  for (size_t i = 0; i < before.frames.size(); ++i) {
    EXPECT_EQ(world.map.frames[i].cam_from_world.translation,
              before.frames[i].cam_from_world.translation);
  }
  EXPECT_EQ(world.map.landmarks[0].point_in_world, before.landmarks[0].point_in_world);
}

}  // namespace
}  // namespace pavemap
