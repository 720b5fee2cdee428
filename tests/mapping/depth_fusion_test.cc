#include "mapping/depth_fusion.h"

#include <gtest/gtest.h>

#include <cmath>

#include "mapping/damage.h"
#include "synthetic_road.h"

namespace pavemap {
namespace {

struct FlightResult {
  std::vector<MapPoint> points;
  FusionStats stats;
  std::vector<DamageCandidate> damage;
  // The same detector as a sink of the fusion, fed tile by tile (deciding regions early).
  std::vector<DamageCandidate> tiled_damage;
  DamageStats tiled_stats;
};

// Flies the small rig at 2 m along +x over the road, one keyframe every `step_m`.
FlightResult FlyAndFuse(const testing::SyntheticRoad& road, const MappingOptions& options,
                        double length_m, double step_m, double disparity_sigma_px,
                        const std::function<void(int, cv::Mat*)>& corrupt = nullptr) {
  const StereoRig rig = testing::SmallRig();
  CollectingSink sink;
  DamageDetector tiled(options.damage, GroundFromMap(Eigen::Vector3d::UnitZ()));
  DepthFusion fusion(options, rig, Eigen::Vector3d::UnitZ(), {&sink, &tiled});
  DamageDetector detector(options.damage, fusion.ground_from_map());
  // Sinks are fixed at construction: run the detector over the collected points afterwards.
  int id = 0;
  for (double x = 0.0; x <= length_m + 1e-9; x += step_m, ++id) {
    FusionFrame frame;
    frame.keyframe_id = id;
    frame.map_from_cam = testing::DownLookingCamera(Eigen::Vector3d(x, 0.1 * std::sin(x), 2.0));
    frame.depth_m = testing::RenderDepth(road, rig, frame.map_from_cam, disparity_sigma_px, 100 + id);
    if (corrupt) corrupt(id, &frame.depth_m);
    fusion.Integrate(frame);
  }
  fusion.Finish();
  detector.Consume(sink.points());
  FlightResult result{sink.points(), fusion.stats(), detector.Candidates(), {}, {}};
  result.tiled_damage = tiled.Candidates(&result.tiled_stats);
  return result;
}

TEST(DepthFusionTest, FusedCloudLiesOnTheTrueSurface) {
  testing::SyntheticRoad road;
  road.potholes.push_back({Eigen::Vector2d(2.0, 0.3), 0.3, 0.2, 0.05});
  MappingOptions options;
  const FlightResult result = FlyAndFuse(road, options, 4.0, 0.2, 0.25);
  ASSERT_GT(result.points.size(), 10000u);
  double sum_sq = 0.0;
  for (const MapPoint& p : result.points) {
    const double error = p.position_in_map.z() - road.Height(p.position_in_map.x(), p.position_in_map.y());
    sum_sq += error * error;
    EXPECT_GE(p.observations, options.fusion.min_views);
    EXPECT_GT(p.confidence, 0.f);
    EXPECT_LE(p.confidence, 1.f);
    EXPECT_NEAR(p.normal_in_map.norm(), 1.f, 1e-4f);
    EXPECT_GT(p.normal_in_map.z(), 0.9f);
  }
  const double rms = std::sqrt(sum_sq / result.points.size());
  // Per-pixel depth noise at 2 m is 3.3 cm; ~100 pixels (about 10 views) per 2 cm cell bring
  // it to ~3.5 mm inside the strip, ~9 mm at its edges (2-3 views).
  EXPECT_LT(rms, 0.0065) << "rms " << rms;

  // The pothole is the one candidate, with about its depth and inner area.
  ASSERT_EQ(result.damage.size(), 1u);
  const DamageCandidate& pothole = result.damage[0];
  EXPECT_LT((pothole.centre_in_map.head<2>() - Eigen::Vector2d(2.0, 0.3)).norm(), 0.05);
  EXPECT_NEAR(pothole.max_depth_m, 0.05, 0.007);
  EXPECT_GT(pothole.area_m2, 0.3 * road.potholes[0].Area());
  EXPECT_LT(pothole.area_m2, 1.1 * road.potholes[0].Area());
}

TEST(DepthFusionTest, SeenOnceAndInconsistentPointsAreDropped) {
  testing::SyntheticRoad road;
  MappingOptions options;
  // Keyframe 5 sees a "car": a 30 cm blob 1 m above the road in the image centre.
  auto add_blob = [](int id, cv::Mat* depth) {
    if (id != 5) return;
    (*depth)(cv::Rect(140, 100, 40, 40)).setTo(cv::Scalar(1.0f));
  };
  const FlightResult result = FlyAndFuse(road, options, 3.0, 0.25, 0.25, add_blob);
  for (const MapPoint& p : result.points) {
    EXPECT_LT(std::abs(p.position_in_map.z() - road.Height(p.position_in_map.x(), p.position_in_map.y())), 0.05)
        << p.position_in_map.transpose();
  }
  EXPECT_GT(result.stats.dropped_seen_once, 0);
  EXPECT_GT(result.stats.hypotheses, static_cast<long>(result.points.size()));
  EXPECT_TRUE(result.damage.empty());
}

TEST(DepthFusionTest, LongFlightKeepsFewTilesInMemoryAndMatchesSingleTile) {
  testing::SyntheticRoad road;
  road.potholes.push_back({Eigen::Vector2d(5.0, 0.0), 0.3, 0.3, 0.04});
  MappingOptions tiled;
  tiled.fusion.tile_size_m = 2.0;
  tiled.fusion.tile_retire_keyframes = 6;
  tiled.surface.window_size_m = 1.5;
  MappingOptions whole = tiled;
  whole.fusion.tile_size_m = 64.0;
  const FlightResult a = FlyAndFuse(road, tiled, 10.0, 0.3, 0.25);
  const FlightResult b = FlyAndFuse(road, whole, 10.0, 0.3, 0.25);
  // 12 m of mapped road in 2 m tiles (two rows across), but only the tiles around the
  // camera are held.
  EXPECT_GE(a.stats.tiles_finished, 12);
  EXPECT_LE(a.stats.max_tiles_in_memory, 12);
  EXPECT_EQ(b.stats.tiles_finished, 4);  // the 64 m tiles meet at the origin
  // Same points except at the tile seams (outlier filter context); same damage.
  EXPECT_NEAR(static_cast<double>(a.points.size()), static_cast<double>(b.points.size()),
              0.01 * b.points.size());
  ASSERT_EQ(a.damage.size(), 1u);
  ASSERT_EQ(b.damage.size(), 1u);
  EXPECT_NEAR(a.damage[0].max_depth_m, b.damage[0].max_depth_m, 0.003);
}

TEST(DepthFusionTest, DamageDecidedAsTilesFinishIsThatOfTheWholeMap) {
  // A pothole across the corner of four 2 m tiles at (6, 0): the detector fed by the fusion
  // tile by tile decides it while the flight goes on and gives the candidate of the whole
  // map exactly.
  testing::SyntheticRoad road;
  road.potholes.push_back({Eigen::Vector2d(6.0, 0.0), 0.3, 0.3, 0.04});
  MappingOptions options;
  options.fusion.tile_size_m = 2.0;
  options.fusion.tile_retire_keyframes = 6;
  options.surface.window_size_m = 1.5;
  const FlightResult r = FlyAndFuse(road, options, 14.0, 0.3, 0.25);
  ASSERT_EQ(r.damage.size(), 1u);
  EXPECT_NEAR(r.damage[0].centre_in_map.x(), 6.0, 0.05);
  EXPECT_NEAR(r.damage[0].centre_in_map.y(), 0.0, 0.05);
  ASSERT_EQ(r.tiled_damage.size(), 1u);
  const DamageCandidate& a = r.tiled_damage[0];
  const DamageCandidate& b = r.damage[0];
  EXPECT_EQ(a.id, b.id);
  EXPECT_TRUE(a.centre_in_map == b.centre_in_map);
  EXPECT_EQ(a.area_m2, b.area_m2);
  EXPECT_EQ(a.max_depth_m, b.max_depth_m);
  EXPECT_TRUE(a.max_depth_noise_m == b.max_depth_noise_m ||
              (std::isnan(a.max_depth_noise_m) && std::isnan(b.max_depth_noise_m)));
  EXPECT_TRUE(a.rim_area_m2 == b.rim_area_m2 ||
              (std::isnan(a.rim_area_m2) && std::isnan(b.rim_area_m2)));
  EXPECT_EQ(a.mean_depth_m, b.mean_depth_m);
  EXPECT_EQ(a.num_points, b.num_points);
  EXPECT_EQ(a.noise_sigma_m, b.noise_sigma_m);
  EXPECT_TRUE(a.polygon_in_map == b.polygon_in_map);
  // The fused points stay within millimetres of their tile.
  EXPECT_EQ(r.tiled_stats.points_beyond_tile, 0);
  EXPECT_LT(r.tiled_stats.max_tile_overhang_m, 0.005);
  EXPECT_EQ(r.tiled_stats.far_noise_regions, 0);
  // The pothole was decided before the end of the flight.
  EXPECT_EQ(r.tiled_stats.closed_early, r.tiled_stats.regions);
}

TEST(DepthFusionTest, SameInputGivesIdenticalOutput) {
  testing::SyntheticRoad road;
  road.potholes.push_back({Eigen::Vector2d(1.5, 0.0), 0.2, 0.2, 0.04});
  const FlightResult a = FlyAndFuse(road, MappingOptions{}, 2.0, 0.25, 0.25);
  const FlightResult b = FlyAndFuse(road, MappingOptions{}, 2.0, 0.25, 0.25);
  ASSERT_EQ(a.points.size(), b.points.size());
  for (size_t i = 0; i < a.points.size(); ++i) {
    ASSERT_EQ(a.points[i].position_in_map, b.points[i].position_in_map);
    ASSERT_EQ(a.points[i].height_m, b.points[i].height_m);
  }
}

TEST(DepthFusionTest, WrongImageSizeIsRejected) {
  const StereoRig rig = testing::SmallRig();
  DepthFusion fusion(MappingOptions{}, rig, Eigen::Vector3d::UnitZ(), {});
  FusionFrame frame;
  frame.depth_m = cv::Mat(10, 10, CV_32FC1, cv::Scalar(1.f));
  EXPECT_THROW(fusion.Integrate(frame), std::invalid_argument);
}

}  // namespace
}  // namespace pavemap
