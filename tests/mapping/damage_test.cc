#include "mapping/damage.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <map>
#include <nlohmann/json.hpp>
#include <opencv2/imgproc.hpp>
#include <random>

#include "geo/enu.h"
#include "mapping/surface_fit.h"
#include "support/test_support.h"
#include "synthetic_road.h"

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

// Stereo-like height noise on a rows x cols grid of 2 cm cells: white noise blurred to a
// ~10 cm correlation length, then scaled to standard deviation `sigma_m`.
cv::Mat CorrelatedNoise(int rows, int cols, double sigma_m, std::mt19937* rng) {
  std::normal_distribution<float> white(0.f, 1.f);
  cv::Mat noise(rows, cols, CV_32F);
  for (int v = 0; v < rows; ++v) {
    for (int u = 0; u < cols; ++u) noise.at<float>(v, u) = white(*rng);
  }
  cv::GaussianBlur(noise, noise, cv::Size(0, 0), 3.0, 3.0, cv::BORDER_REFLECT);
  cv::Scalar mean, stddev;
  cv::meanStdDev(noise, mean, stddev);
  return (noise - mean[0]) * (sigma_m / stddev[0]);
}

// A fused map as the detector sees it, made the hard way: a 6 m x 4 m strip on a 2 cm grid
// (camber, a 12 cm kerb along y = -1.4 m with a raised verge behind it), stereo-like height
// noise that is correlated over ~10 cm (white noise blurred, sigma_m after blurring), the
// strip's outer rim biased low (the one-sided depth errors at the edge of the mapped area),
// heights above the road from the robust surface fit and the smoothing of the map, and the
// given potholes.
std::vector<MapPoint> NoisyStripMap(const std::vector<testing::SyntheticPothole>& potholes,
                                    double sigma_m, unsigned seed) {
  constexpr double kCell = 0.02, kX0 = 0.0, kY0 = -2.0;
  constexpr int kNx = 300, kNy = 200;
  constexpr double kKerbY = -1.4, kKerbHeight = 0.12;
  constexpr double kRimWidth = 0.08, kRimBias = -0.03;
  std::mt19937 rng(seed);
  const cv::Mat noise = CorrelatedNoise(kNy, kNx, sigma_m, &rng);

  testing::SyntheticRoad road;
  road.potholes = potholes;
  std::vector<Eigen::Vector3d> xyh;
  for (int v = 0; v < kNy; ++v) {
    for (int u = 0; u < kNx; ++u) {
      const double x = kX0 + (u + 0.5) * kCell, y = kY0 + (v + 0.5) * kCell;
      double h = road.Height(x, y) + noise.at<float>(v, u);
      if (y < kKerbY) h += kKerbHeight;
      const double to_rim = std::min({x - kX0, kX0 + kNx * kCell - x, y - kY0, kY0 + kNy * kCell - y});
      if (to_rim < kRimWidth) h += kRimBias * (1.0 - to_rim / kRimWidth);
      xyh.emplace_back(x, y, h);
    }
  }
  const SurfaceFitOptions fit;  // the map's defaults: quadratic, 2 m windows, 8 cm smoothing
  std::vector<float> raw;
  std::vector<Eigen::Vector3f> normals;
  HeightsAboveRoad(xyh, static_cast<int>(xyh.size()), fit, &raw, &normals);
  std::vector<float> smoothed;
  SmoothHeights(xyh, raw, std::vector<float>(raw.size(), 1.f), static_cast<int>(xyh.size()),
                fit.smoothing_radius_m, fit.step_threshold_m, &smoothed);
  std::vector<MapPoint> points;
  for (size_t i = 0; i < xyh.size(); ++i) {
    if (!std::isfinite(smoothed[i])) continue;
    MapPoint p;
    p.position_in_map = xyh[i];
    p.height_m = smoothed[i];
    p.observations = 8;
    points.push_back(p);
  }
  return points;
}

DamageOptions WithoutEnclosureAndSignificance() {
  DamageOptions options;
  options.border_margin_m = 0.0;
  options.min_mean_depth_sigmas = 0.0;
  options.min_max_depth_sigmas = 0.0;
  return options;
}

TEST(DamageTest, NoiseKerbAndMapBorderGiveNoCandidateButPotholesAreFound) {
  // Without the enclosure and significance tests the noisy strip has false candidates (so
  // this scene does exercise them) ...
  const std::vector<MapPoint> intact = NoisyStripMap({}, 0.010, 7);
  DamageDetector plain(WithoutEnclosureAndSignificance(), Eigen::Matrix3d::Identity());
  plain.Consume(intact);
  EXPECT_GE(plain.Candidates().size(), 10u);
  // ... with them, none.
  DamageDetector detector(DamageOptions{}, Eigen::Matrix3d::Identity());
  detector.Consume(intact);
  DamageStats stats;
  EXPECT_TRUE(detector.Candidates(&stats).empty());
  EXPECT_GT(stats.rejected_border, 0);
  EXPECT_GT(stats.rejected_noise, 0);
  // The noise estimate: the 10 mm of the blurred noise, reduced by the map's smoothing.
  const double sigma = detector.NoiseSigma(Eigen::Vector2d(3.0, 0.0));
  EXPECT_GT(sigma, 0.004);
  EXPECT_LT(sigma, 0.009);

  // A 3 cm and a 6 cm pothole in 6 mm noise (a 3-4 m flight): exactly these two, with
  // their depths.
  const std::vector<testing::SyntheticPothole> potholes = {
      {Eigen::Vector2d(1.5, 0.5), 0.18, 0.14, 0.03}, {Eigen::Vector2d(4.2, -0.6), 0.3, 0.22, 0.06}};
  DamageDetector damaged(DamageOptions{}, Eigen::Matrix3d::Identity());
  damaged.Consume(NoisyStripMap(potholes, 0.006, 7));
  const std::vector<DamageCandidate> candidates = damaged.Candidates();
  ASSERT_EQ(candidates.size(), 2u);
  for (const testing::SyntheticPothole& pothole : potholes) {
    int matched = 0;
    for (const DamageCandidate& c : candidates) {
      if ((c.centre_in_map.head<2>() - pothole.centre).norm() > 0.1) continue;
      ++matched;
      EXPECT_NEAR(c.max_depth_m, pothole.depth_m, 0.01);
      EXPECT_GE(c.significance, DamageOptions{}.min_mean_depth_sigmas);
      EXPECT_GT(c.area_m2, 0.3 * pothole.Area());
      EXPECT_LT(c.area_m2, 1.3 * pothole.Area());
    }
    EXPECT_EQ(matched, 1) << "pothole at " << pothole.centre.transpose();
  }
}

// Two flat-floored potholes (walls over the outer 30 % of the radius) on NoisyStripMap's strip.
std::vector<testing::SyntheticPothole> FlatFlooredPotholes() {
  return {{Eigen::Vector2d(1.5, 0.4), 0.30, 0.22, 0.05},
          {Eigen::Vector2d(4.3, -0.5), 0.26, 0.20, 0.04}};
}

TEST(DamageTest, MaxDepthHasTheNoiseMaximumTakenOff) {
  // Flat-floored potholes in correlated noise: the deepest disc mean reads deep by the
  // noise's maximum over the floor; the same maximum measured on copies of the floor on the
  // road nearby takes that off. Over several noise draws (fixed seeds) the raw maximum's
  // mean error is clearly positive and the reported max depth's mean error is near zero.
  const std::vector<testing::SyntheticPothole> potholes = FlatFlooredPotholes();
  double sum_raw_error = 0.0, sum_error = 0.0;
  int n = 0;
  for (unsigned seed = 1; seed <= 8; ++seed) {
    const std::vector<MapPoint> map = NoisyStripMap(potholes, 0.006, seed);
    DamageDetector detector(DamageOptions{}, Eigen::Matrix3d::Identity());
    detector.Consume(map);
    DamageOptions raw_options;
    raw_options.subtract_noise_maximum = false;
    DamageDetector raw_detector(raw_options, Eigen::Matrix3d::Identity());
    raw_detector.Consume(map);
    const std::vector<DamageCandidate> candidates = detector.Candidates();
    const std::vector<DamageCandidate> raw = raw_detector.Candidates();
    ASSERT_EQ(candidates.size(), raw.size());
    for (size_t i = 0; i < candidates.size(); ++i) {
      for (const testing::SyntheticPothole& pothole : potholes) {
        if ((candidates[i].centre_in_map.head<2>() - pothole.centre).norm() > 0.1) continue;
        ASSERT_TRUE(std::isfinite(candidates[i].max_depth_noise_m)) << "seed " << seed;
        EXPECT_NEAR(candidates[i].max_depth_m + candidates[i].max_depth_noise_m, raw[i].max_depth_m,
                    1e-12);
        EXPECT_TRUE(std::isnan(raw[i].max_depth_noise_m));
        sum_raw_error += raw[i].max_depth_m - pothole.depth_m;
        sum_error += candidates[i].max_depth_m - pothole.depth_m;
        ++n;
      }
    }
  }
  ASSERT_GE(n, 14);
  const double mean_raw_error = sum_raw_error / n, mean_error = sum_error / n;
  // Measured: raw +0.81 cm, reported -0.07 cm (16 potholes; the spread of one draw is +-0.6 cm:
  // the noise is correlated over ~10 cm, so a floor holds only a few independent blobs).
  EXPECT_GT(mean_raw_error, 0.005);
  EXPECT_LT(std::abs(mean_error), 0.0025);
  EXPECT_LT(std::abs(mean_error), 0.3 * mean_raw_error);
}

TEST(DamageTest, RimAreaReachesWhereTheMapReturnsToTheRoad) {
  // The area deeper than the threshold misses the potholes' sloping walls (the outer 30 % of
  // the radius here); the rim area grows the region to where the disc depth is back within
  // the road's noise, close to the whole ellipse.
  const std::vector<testing::SyntheticPothole> potholes = FlatFlooredPotholes();
  double sum_area_error = 0.0, sum_rim_error = 0.0;
  int n = 0;
  for (unsigned seed = 1; seed <= 4; ++seed) {
    DamageDetector detector(DamageOptions{}, Eigen::Matrix3d::Identity());
    detector.Consume(NoisyStripMap(potholes, 0.002, seed));
    for (const DamageCandidate& c : detector.Candidates()) {
      for (const testing::SyntheticPothole& pothole : potholes) {
        if ((c.centre_in_map.head<2>() - pothole.centre).norm() > 0.1) continue;
        ASSERT_TRUE(std::isfinite(c.rim_area_m2));
        const double rim_error = c.rim_area_m2 / pothole.Area() - 1.0;
        EXPECT_LT(std::abs(rim_error), 0.1) << "seed " << seed;
        sum_area_error += c.area_m2 / pothole.Area() - 1.0;
        sum_rim_error += rim_error;
        ++n;
      }
    }
  }
  ASSERT_EQ(n, 8);
  // Measured: area -20 %, rim -1 % on average (each rim within -6 / +3 %).
  EXPECT_LT(sum_area_error / n, -0.15);
  EXPECT_LT(std::abs(sum_rim_error / n), 0.05);
}

TEST(DamageTest, ShallowDepressionInStrongNoiseIsNotSignificant) {
  // The same 3 cm pothole is found in 6 mm noise but not in 15 mm noise (a 7 m flight): the
  // threshold follows the local noise instead of producing a field of noise candidates.
  const std::vector<testing::SyntheticPothole> pothole = {{Eigen::Vector2d(3.0, 0.5), 0.18, 0.14, 0.03}};
  DamageDetector quiet(DamageOptions{}, Eigen::Matrix3d::Identity());
  quiet.Consume(NoisyStripMap(pothole, 0.006, 11));
  EXPECT_EQ(quiet.Candidates().size(), 1u);
  DamageDetector noisy(DamageOptions{}, Eigen::Matrix3d::Identity());
  noisy.Consume(NoisyStripMap(pothole, 0.015, 11));
  DamageStats stats;
  EXPECT_TRUE(noisy.Candidates(&stats).empty());
  EXPECT_GT(stats.regions, 5);  // the noise does make depressed regions
}

TEST(DamageTest, RegionAtTheMapEdgeIsNotEnclosed) {
  // A depression cut by the edge of the mapped area (only its inner half is mapped) is not a
  // candidate; the same depression 0.5 m inside is.
  auto patch = [](double centre_x) {
    std::vector<MapPoint> points = PatchWithDepression(0.0, 0, 0, 0, 0);
    std::vector<MapPoint> kept;
    for (MapPoint& p : points) {
      const double dx = p.position_in_map.x() - centre_x, dy = p.position_in_map.y() - 1.0;
      if (dx * dx + dy * dy < 0.15 * 0.15) {
        p.height_m = -0.04f;
        p.position_in_map.z() = -0.04;
      }
      if (p.position_in_map.x() < 1.6) kept.push_back(p);  // the map ends at x = 1.6 m
    }
    return kept;
  };
  DamageDetector at_edge(DamageOptions{}, Eigen::Matrix3d::Identity());
  at_edge.Consume(patch(1.6));
  DamageStats stats;
  EXPECT_TRUE(at_edge.Candidates(&stats).empty());
  EXPECT_EQ(stats.rejected_border, 1);
  DamageDetector inside(DamageOptions{}, Eigen::Matrix3d::Identity());
  inside.Consume(patch(1.0));
  EXPECT_EQ(inside.Candidates().size(), 1u);
}


// A 16 m x 4 m map on a 2 cm grid (one point per detector cell): correlated height noise
// (blurred white noise, 8 mm), the outer 8 cm biased 3 cm low, and three 4 cm deep
// 0.4 m x 0.3 m potholes: across the tile corner at (6, 2), across the tile border y = 2 at
// x = 9, and inside a tile at (12.5, 1.2) (2 m tiles).
std::vector<MapPoint> LongNoisyMap(unsigned seed, int length_m = 16) {
  constexpr double kCell = 0.02;
  const int kNx = 50 * length_m, kNy = 200;
  std::mt19937 rng(seed);
  const cv::Mat noise = CorrelatedNoise(kNy, kNx, 0.008, &rng);
  const Eigen::Vector2d centres[] = {{6.0, 2.0}, {9.0, 2.0}, {12.5, 1.2}};
  std::vector<MapPoint> points;
  for (int v = 0; v < kNy; ++v) {
    for (int u = 0; u < kNx; ++u) {
      const double x = (u + 0.5) * kCell, y = (v + 0.5) * kCell;
      double h = noise.at<float>(v, u);
      for (const Eigen::Vector2d& c : centres) {
        if (std::abs(x - c.x()) < 0.2 && std::abs(y - c.y()) < 0.15) h -= 0.04;
      }
      const double to_rim = std::min({x, kNx * kCell - x, y, kNy * kCell - y});
      if (to_rim < 0.08) h -= 0.03 * (1.0 - to_rim / 0.08);
      MapPoint p;
      p.position_in_map = Eigen::Vector3d(x, y, h);
      p.height_m = static_cast<float>(h);
      p.observations = 6;
      points.push_back(p);
    }
  }
  return points;
}

// The map's points split into 2 m tiles, with two rings of empty tiles around it (key,
// points), in key order: along x, column by column.
std::map<std::pair<int, int>, std::vector<MapPoint>> SplitIntoTiles(const std::vector<MapPoint>& points,
                                                                    double size_m, int length_m = 16) {
  std::map<std::pair<int, int>, std::vector<MapPoint>> tiles;
  for (int kx = -2; kx <= length_m / 2 + 1; ++kx) {
    for (int ky = -2; ky <= 3; ++ky) tiles[{kx, ky}];
  }
  for (const MapPoint& p : points) {
    tiles[{static_cast<int>(std::floor(p.position_in_map.x() / size_m)),
           static_cast<int>(std::floor(p.position_in_map.y() / size_m))}]
        .push_back(p);
  }
  return tiles;
}

void ExpectSameCandidates(const std::vector<DamageCandidate>& a, const std::vector<DamageCandidate>& b) {
  ASSERT_EQ(a.size(), b.size());
  for (size_t i = 0; i < a.size(); ++i) {
    SCOPED_TRACE("candidate " + std::to_string(i));
    EXPECT_EQ(a[i].id, b[i].id);
    EXPECT_TRUE(a[i].centre_in_map == b[i].centre_in_map);
    EXPECT_EQ(a[i].area_m2, b[i].area_m2);
    EXPECT_EQ(a[i].max_depth_m, b[i].max_depth_m);
    EXPECT_TRUE(a[i].max_depth_noise_m == b[i].max_depth_noise_m ||
                (std::isnan(a[i].max_depth_noise_m) && std::isnan(b[i].max_depth_noise_m)));
    EXPECT_TRUE(a[i].rim_area_m2 == b[i].rim_area_m2 ||
                (std::isnan(a[i].rim_area_m2) && std::isnan(b[i].rim_area_m2)));
    EXPECT_EQ(a[i].mean_depth_m, b[i].mean_depth_m);
    EXPECT_EQ(a[i].num_points, b[i].num_points);
    EXPECT_EQ(a[i].noise_sigma_m, b[i].noise_sigma_m);
    EXPECT_EQ(a[i].significance, b[i].significance);
    EXPECT_TRUE(a[i].polygon_in_map == b[i].polygon_in_map);
  }
}

TEST(DamageTest, RegionsDecidedTileByTileAreThoseOfTheWholeMap) {
  constexpr double kTile = 2.0;
  const std::vector<MapPoint> points = LongNoisyMap(5);
  const auto tiles = SplitIntoTiles(points, kTile);
  // Flight order (along x, column by column), the reverse, and a revisit-like order in which
  // the last quarter of the corner pothole comes after every other tile.
  std::vector<std::pair<int, int>> along;
  for (const auto& [key, unused] : tiles) along.push_back(key);
  std::vector<std::pair<int, int>> reverse(along.rbegin(), along.rend());
  std::vector<std::pair<int, int>> corner_last;
  for (const auto& key : along) {
    if (key != std::make_pair(3, 1)) corner_last.push_back(key);
  }
  corner_last.emplace_back(3, 1);

  int order_index = 0;
  for (const auto& order : {along, reverse, corner_last}) {
    SCOPED_TRACE("order " + std::to_string(order_index++));
    DamageDetector whole(DamageOptions{}, Eigen::Matrix3d::Identity());
    DamageDetector tiled(DamageOptions{}, Eigen::Matrix3d::Identity());
    for (const auto& key : order) {
      whole.Consume(tiles.at(key));
      MapTile tile;
      tile.x = key.first;
      tile.y = key.second;
      tile.size_m = kTile;
      tiled.ConsumeTile(tile, tiles.at(key));
    }
    DamageStats whole_stats, tiled_stats;
    const std::vector<DamageCandidate> expected = whole.Candidates(&whole_stats);
    const std::vector<DamageCandidate> got = tiled.Candidates(&tiled_stats);
    // The scene exercises every test: the three potholes found (and one 0.03 m^2 noise
    // blob), noise regions dropped by each test.
    ASSERT_EQ(expected.size(), 4u);
    EXPECT_GT(whole_stats.rejected_small, 10);
    EXPECT_GT(whole_stats.rejected_border, 0);
    EXPECT_GT(whole_stats.rejected_noise, 0);
    EXPECT_EQ(whole_stats.closed_early, 0);
    // Nothing lost, duplicated or changed: the same candidates, bit for bit, and the same
    // regions, all decided before the end.
    ExpectSameCandidates(got, expected);
    // ... including the max depth's noise maximum, which reads the road around each region.
    for (const DamageCandidate& c : got) {
      EXPECT_TRUE(std::isfinite(c.max_depth_noise_m)) << c.id;
      EXPECT_GE(c.rim_area_m2, c.area_m2) << c.id;
    }
    EXPECT_EQ(tiled_stats.regions, whole_stats.regions);
    EXPECT_EQ(tiled_stats.rejected_small, whole_stats.rejected_small);
    EXPECT_EQ(tiled_stats.rejected_border, whole_stats.rejected_border);
    EXPECT_EQ(tiled_stats.rejected_noise, whole_stats.rejected_noise);
    EXPECT_EQ(tiled_stats.closed_early, tiled_stats.regions);
    EXPECT_EQ(tiled_stats.points_beyond_tile, 0);
    EXPECT_EQ(tiled_stats.far_noise_regions, 0);
    // The potholes across tile borders are one candidate each with their whole area
    // (20 x 15 cells of 2 cm, a few more where the noise joins in).
    for (const Eigen::Vector2d& centre : {Eigen::Vector2d(6.0, 2.0), Eigen::Vector2d(9.0, 2.0),
                                          Eigen::Vector2d(12.5, 1.2)}) {
      int matched = 0;
      for (const DamageCandidate& c : got) {
        if ((c.centre_in_map.head<2>() - centre).norm() > 0.05) continue;
        ++matched;
        EXPECT_NEAR(c.area_m2, 0.125, 0.006) << centre.transpose();
        EXPECT_NEAR(c.mean_depth_m, 0.035, 0.006) << centre.transpose();
      }
      EXPECT_EQ(matched, 1) << centre.transpose();
    }
    // Nothing is kept once every tile is done.
    EXPECT_EQ(tiled.memory().cells, 0u);
    EXPECT_EQ(tiled.memory().chunks, 0u);
    EXPECT_EQ(tiled.memory().noise_blocks, 0u);
  }
}

TEST(DamageTest, MemoryFollowsTheUnfinishedMapNotTheFlight) {
  // Fed along the map, the detector holds the cells of a few tiles around the last one; on a
  // map twice as long it holds no more, while keeping everything would take twice as much.
  size_t kept[2] = {0, 0}, all[2] = {0, 0};
  for (int k = 0; k < 2; ++k) {
    const int length_m = 16 * (k + 1);
    DamageDetector whole(DamageOptions{}, Eigen::Matrix3d::Identity());
    DamageDetector tiled(DamageOptions{}, Eigen::Matrix3d::Identity());
    for (const auto& [key, tile_points] : SplitIntoTiles(LongNoisyMap(5, length_m), 2.0, length_m)) {
      whole.Consume(tile_points);
      MapTile tile;
      tile.x = key.first;
      tile.y = key.second;
      tile.size_m = 2.0;
      tiled.ConsumeTile(tile, tile_points);
    }
    ExpectSameCandidates(tiled.Candidates(), whole.Candidates());
    EXPECT_EQ(whole.memory().max_cells, whole.memory().cells);
    kept[k] = tiled.memory().max_cells;
    all[k] = whole.memory().cells;
    EXPECT_LT(tiled.memory().max_chunks, whole.memory().chunks);
    EXPECT_LT(tiled.memory().max_noise_blocks, whole.memory().noise_blocks);
  }
  EXPECT_GT(all[1], all[0] * 18 / 10);
  EXPECT_LT(kept[0], all[0] * 7 / 10);
  EXPECT_LT(kept[1], kept[0] * 12 / 10);
}

TEST(DamageTest, AreasNextToTilesNeverEmittedAreDecidedAtTheEnd) {
  // Without the empty tiles around the map (DepthFusion never makes tiles beyond the mapped
  // strip), the regions near the map's outer border stay undecided, in memory, until
  // Candidates; the result is the same.
  constexpr double kTile = 2.0;
  const std::vector<MapPoint> points = LongNoisyMap(9);
  DamageDetector whole(DamageOptions{}, Eigen::Matrix3d::Identity());
  DamageDetector tiled(DamageOptions{}, Eigen::Matrix3d::Identity());
  for (const auto& [key, tile_points] : SplitIntoTiles(points, kTile)) {
    if (tile_points.empty()) continue;
    whole.Consume(tile_points);
    MapTile tile;
    tile.x = key.first;
    tile.y = key.second;
    tile.size_m = kTile;
    tiled.ConsumeTile(tile, tile_points);
  }
  DamageStats whole_stats, tiled_stats;
  ExpectSameCandidates(tiled.Candidates(&tiled_stats), whole.Candidates(&whole_stats));
  EXPECT_EQ(tiled_stats.regions, whole_stats.regions);
  EXPECT_GT(tiled_stats.closed_early, 0);
  EXPECT_LT(tiled_stats.closed_early, tiled_stats.regions);
  EXPECT_GT(tiled.memory().cells, 0u);
}

TEST(DamageTest, PointsOfUnknownOriginTurnEarlyDecisionsOff) {
  // A detector fed with Consume after ConsumeTile keeps everything from then on, and a tile
  // in another ground frame is not trusted either: the results stay those of the whole map.
  const std::vector<MapPoint> points = LongNoisyMap(5);
  const auto tiles = SplitIntoTiles(points, 2.0);
  DamageDetector whole(DamageOptions{}, Eigen::Matrix3d::Identity());
  DamageDetector rotated(DamageOptions{}, Eigen::Matrix3d::Identity());
  for (const auto& [key, tile_points] : tiles) {
    whole.Consume(tile_points);
    MapTile tile;
    tile.x = key.first;
    tile.y = key.second;
    tile.size_m = 2.0;
    tile.ground_from_map = Eigen::Matrix3d(Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitZ()));
    rotated.ConsumeTile(tile, tile_points);
  }
  DamageStats stats;
  ExpectSameCandidates(rotated.Candidates(&stats), whole.Candidates());
  EXPECT_EQ(stats.closed_early, 0);
  EXPECT_EQ(rotated.memory().cells, whole.memory().cells);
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
            "rim_area_m2,max_depth_m,max_depth_noise_m,mean_depth_m,num_points,noise_sigma_m,"
            "significance,polygon_wkt");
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
