// Agreement with the field's reference tool: evo's APE (SE(3)-aligned, 3-D) and RPE
// (δ = 10 m, consecutive pairs) on KITTI 00 with an ORB-SLAM2 estimate, figures from
// ../shared/data/trajectories/kitti00/README (evo_ape / evo_rpe).

#include <gtest/gtest.h>

#include <filesystem>

#include "eval/reference.h"
#include "eval/trajectory_metrics.h"
#include "support/test_support.h"

namespace pavemap {
namespace {

constexpr double kTolerance = 1e-4;  // metres; evo prints 5 decimals

class KittiEvoTest : public ::testing::Test {
 protected:
  void SetUp() override {
    PAVEMAP_SKIP_WITHOUT_SHARED_DATA("trajectories/kitti00");
    const std::string dir = testing::SharedDataDir() + "/trajectories/kitti00/";
    reference_ = LoadPoseReference(dir + "KITTI_00_gt.txt", dir + "KITTI_00_gt_times.txt",
                                   /*is_enu=*/false);
    estimate_path_ = dir + "KITTI_00_ORB.txt";
    estimate_ = LoadTrajectory(estimate_path_, dir + "KITTI_00_gt_times.txt");
  }
  ReferenceTrajectory reference_;
  std::string estimate_path_;
  std::vector<StampedPose> estimate_;
};

TEST_F(KittiEvoTest, ApeAfterSe3AlignmentMatchesEvo) {
  EvalOptions options;
  options.alignment = AlignmentType::kSe3;
  const EstimateEvaluation e =
      EvaluateEstimate(estimate_, "orb", estimate_path_, reference_, options);
  EXPECT_EQ(e.num_used, 4541);
  EXPECT_EQ(e.ate_3d.count, 4541);
  EXPECT_NEAR(e.ate_3d.rmse, 1.30345, kTolerance);
  EXPECT_NEAR(e.ate_3d.mean, 1.15700, kTolerance);
  EXPECT_NEAR(e.ate_3d.median, 1.06562, kTolerance);
  EXPECT_NEAR(e.ate_3d.sd, 0.60028, kTolerance);
  EXPECT_NEAR(e.ate_3d.min, 0.06931, kTolerance);
  EXPECT_NEAR(e.ate_3d.max, 3.58795, kTolerance);
}

TEST_F(KittiEvoTest, RpeTenMetresConsecutivePairsMatchesEvo) {
  EvalOptions options;
  options.rpe_delta = 10.0;
  options.rpe_delta_unit = DeltaUnit::kMeters;
  options.rpe_pairs_from = PairsFrom::kEstimate;  // evo_rpe's default
  const EstimateEvaluation e =
      EvaluateEstimate(estimate_, "orb", estimate_path_, reference_, options);
  ASSERT_TRUE(e.has_rpe);
  EXPECT_EQ(e.rpe_translation.count, 353);
  EXPECT_NEAR(e.rpe_translation.rmse, 0.22626, kTolerance);
  EXPECT_NEAR(e.rpe_translation.mean, 0.16902, kTolerance);
  EXPECT_NEAR(e.rpe_translation.median, 0.13848, kTolerance);
  EXPECT_NEAR(e.rpe_translation.max, 1.27221, kTolerance);
}

TEST_F(KittiEvoTest, RpePairsFromReferencePathDifferFromEvosDefault) {
  // Walking the ground truth's path instead selects other pairs (356, not 353): this is why
  // the pair source is an option and the evo default is the estimate.
  EvalOptions options;
  options.rpe_pairs_from = PairsFrom::kReference;
  const EstimateEvaluation e =
      EvaluateEstimate(estimate_, "orb", estimate_path_, reference_, options);
  EXPECT_EQ(e.rpe_translation.count, 356);
  EXPECT_GT(std::abs(e.rpe_translation.rmse - 0.22626), 1e-3);
}

}  // namespace
}  // namespace pavemap
