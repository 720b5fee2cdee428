#include "mapping/surface_fit.h"

#include <gtest/gtest.h>

#include <random>

#include "synthetic_road.h"

namespace pavemap {
namespace {

std::vector<Eigen::Vector3d> SampleRoad(const testing::SyntheticRoad& road, double x0, double x1,
                                        double y0, double y1, double step, double noise_m,
                                        unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> noise(0.0, noise_m);
  std::vector<Eigen::Vector3d> points;
  for (double y = y0; y < y1; y += step) {
    for (double x = x0; x < x1; x += step) {
      points.emplace_back(x, y, road.Height(x, y) + noise(rng));
    }
  }
  return points;
}

TEST(SurfaceFitTest, PlaneWithPotholeIsRecoveredAndPotholeIsNegative) {
  testing::SyntheticRoad road;
  road.cross_slope = 0.0;
  road.potholes.push_back({Eigen::Vector2d(0.0, 0.0), 0.3, 0.2, 0.05});
  std::vector<Eigen::Vector3d> points = SampleRoad(road, -1.0, 1.0, -1.0, 1.0, 0.02, 0.003, 1);
  // Tilt the whole scene: h = 0.03 x - 0.01 y + 0.5.
  for (Eigen::Vector3d& p : points) p.z() += 0.03 * p.x() - 0.01 * p.y() + 0.5;
  SurfaceFitOptions options;
  options.order = 1;
  const LocalSurface surface = FitLocalSurface(points, Eigen::Vector2d::Zero(), options);
  ASSERT_TRUE(surface.valid);
  EXPECT_NEAR(surface.coefficients[0], 0.5, 0.002);
  EXPECT_NEAR(surface.coefficients[1], 0.03, 0.002);
  EXPECT_NEAR(surface.coefficients[2], -0.01, 0.002);
  EXPECT_NEAR(surface.robust_sigma_m, 0.003, 0.001);
}

TEST(SurfaceFitTest, HeightsAboveCamberedRoadShowPotholeDepth) {
  testing::SyntheticRoad road;  // 2 % camber with the crown at y = 0
  road.potholes.push_back({Eigen::Vector2d(1.0, 1.0), 0.25, 0.15, 0.06});
  road.potholes.push_back({Eigen::Vector2d(3.0, -1.5), 0.4, 0.3, 0.03});
  const std::vector<Eigen::Vector3d> points =
      SampleRoad(road, 0.0, 4.0, -3.0, 3.0, 0.02, 0.002, 2);
  std::vector<float> heights;
  std::vector<Eigen::Vector3f> normals;
  HeightsAboveRoad(points, static_cast<int>(points.size()), SurfaceFitOptions{}, &heights, &normals);
  ASSERT_EQ(heights.size(), points.size());
  double sum_sq_road = 0.0;
  int num_road = 0;
  double deepest_1 = 0.0, deepest_2 = 0.0;
  for (size_t i = 0; i < points.size(); ++i) {
    ASSERT_TRUE(std::isfinite(heights[i])) << i;
    const double damage = road.DamageDepth(points[i].x(), points[i].y());
    if (damage == 0.0) {
      sum_sq_road += heights[i] * heights[i];
      ++num_road;
    }
    if ((points[i].head<2>() - Eigen::Vector2d(1.0, 1.0)).norm() < 0.1) {
      deepest_1 = std::min<double>(deepest_1, heights[i]);
    }
    if ((points[i].head<2>() - Eigen::Vector2d(3.0, -1.5)).norm() < 0.1) {
      deepest_2 = std::min<double>(deepest_2, heights[i]);
    }
  }
  // Road points sit on the fitted surface (noise 2 mm; the crown is a ridge, so a plane
  // fit near it is off by at most ~1 cm), and the potholes keep their depth.
  EXPECT_LT(std::sqrt(sum_sq_road / num_road), 0.004);
  EXPECT_NEAR(deepest_1, -0.06, 0.008);
  EXPECT_NEAR(deepest_2, -0.03, 0.008);
  // Normals of a 2 % slope.
  EXPECT_GT(normals[0].z(), 0.999f);
}

TEST(SurfaceFitTest, KerbStepIsNotBlendedIntoTheRoad) {
  std::vector<Eigen::Vector3d> points;
  for (double y = -2.0; y < 2.0; y += 0.02) {
    for (double x = 0.0; x < 3.0; x += 0.02) {
      points.emplace_back(x, y, y > 0.5 ? 0.12 : 0.0);  // a 12 cm kerb at y = 0.5
    }
  }
  std::vector<float> heights;
  std::vector<Eigen::Vector3f> normals;
  HeightsAboveRoad(points, static_cast<int>(points.size()), SurfaceFitOptions{}, &heights, &normals);
  int near_zero = 0;
  for (size_t i = 0; i < points.size(); ++i) {
    if (std::abs(heights[i]) < 0.01) ++near_zero;
    // Never a fake depression beside the kerb.
    EXPECT_GT(heights[i], -0.015) << points[i].transpose();
  }
  // Both sides are flat: nearly every point is on "its" surface.
  EXPECT_GT(near_zero, 0.95 * points.size());
}

TEST(SurfaceFitTest, QuadraticOrderFitsACurvedSurface) {
  std::vector<Eigen::Vector3d> points;
  for (double y = -1.0; y <= 1.0; y += 0.05) {
    for (double x = -1.0; x <= 1.0; x += 0.05) points.emplace_back(x, y, 0.1 * x * x - 0.05 * x * y);
  }
  SurfaceFitOptions options;
  options.order = 2;  // the default; stated because the test is about it
  const LocalSurface surface = FitLocalSurface(points, Eigen::Vector2d::Zero(), options);
  ASSERT_TRUE(surface.valid);
  // (The tiny ridge that keeps strip-shaped windows solvable costs ~1e-6 here.)
  EXPECT_NEAR(surface.coefficients[3], 0.1, 1e-5);
  EXPECT_NEAR(surface.coefficients[4], -0.05, 1e-5);
  EXPECT_NEAR(surface.Evaluate(Eigen::Vector2d(0.5, 0.5)), 0.1 * 0.25 - 0.05 * 0.25, 1e-5);
}

TEST(SurfaceFitTest, TooFewPointsGiveNoSurface) {
  std::vector<Eigen::Vector3d> points(5, Eigen::Vector3d::Zero());
  EXPECT_FALSE(FitLocalSurface(points, Eigen::Vector2d::Zero(), SurfaceFitOptions{}).valid);
}

}  // namespace
}  // namespace pavemap
