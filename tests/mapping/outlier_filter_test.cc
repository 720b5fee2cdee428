// StatisticalOutlierInliers must decide exactly as PCL's StatisticalOutlierRemoval, which it
// replaces in the map stage (same statistic, its neighbours from a grid instead of a k-d tree).
#include <gtest/gtest.h>
#include <pcl/filters/statistical_outlier_removal.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>

#include <random>
#include <vector>

#include "mapping/depth_fusion.h"

namespace pavemap {
namespace {

std::vector<char> PclInliers(const std::vector<Eigen::Vector3d>& points, int mean_k,
                             double stddev_mul) {
  pcl::PointCloud<pcl::PointXYZ>::Ptr cloud(new pcl::PointCloud<pcl::PointXYZ>);
  for (const Eigen::Vector3d& p : points) {
    cloud->points.emplace_back(static_cast<float>(p.x()), static_cast<float>(p.y()),
                               static_cast<float>(p.z()));
  }
  cloud->width = static_cast<std::uint32_t>(cloud->points.size());
  cloud->height = 1;
  cloud->is_dense = true;
  pcl::StatisticalOutlierRemoval<pcl::PointXYZ> filter;
  filter.setInputCloud(cloud);
  filter.setMeanK(mean_k);
  filter.setStddevMulThresh(stddev_mul);
  pcl::Indices kept;
  filter.filter(kept);
  std::vector<char> keep(points.size(), 0);
  for (const auto index : kept) keep[index] = 1;
  return keep;
}

// Fused voxels as the map stage has them: at most one per 2 cm cell (a jittered grid with
// holes), a few cm of height noise, and a share of outliers above and below the road.
std::vector<Eigen::Vector3d> VoxelCloud(unsigned seed, double size_m, double outlier_share) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  std::normal_distribution<double> noise(0.0, 0.005);
  std::vector<Eigen::Vector3d> points;
  const double cell = 0.02;
  const int cells = static_cast<int>(size_m / cell);
  for (int iy = 0; iy < cells; ++iy) {
    for (int ix = 0; ix < cells; ++ix) {
      if (unit(rng) < 0.3) continue;  // unobserved cell
      const double x = (ix + unit(rng)) * cell - 0.5 * size_m;
      const double y = (iy + unit(rng)) * cell - 0.5 * size_m;
      double h = 0.02 * x + noise(rng);
      if (unit(rng) < outlier_share) h += (unit(rng) < 0.5 ? -1.0 : 1.0) * (0.03 + 0.2 * unit(rng));
      points.emplace_back(x, y, h);
    }
  }
  // A few isolated points off the strip.
  for (int i = 0; i < 20; ++i) {
    points.emplace_back(size_m * (unit(rng) - 0.5) * 3.0, size_m * (unit(rng) - 0.5) * 3.0, unit(rng));
  }
  return points;
}

int CountRemoved(const std::vector<char>& keep) {
  int removed = 0;
  for (char k : keep) removed += k ? 0 : 1;
  return removed;
}

TEST(StatisticalOutlierInliersTest, SameDecisionsAsPclOnVoxelClouds) {
  for (unsigned seed : {1u, 2u}) {
    const std::vector<Eigen::Vector3d> points = VoxelCloud(seed, 2.0, 0.02);
    for (const auto& [mean_k, stddev_mul] : {std::pair<int, double>(16, 2.5), {8, 1.0}, {30, 0.5}}) {
      const std::vector<char> expected = PclInliers(points, mean_k, stddev_mul);
      const std::vector<char> actual = StatisticalOutlierInliers(points, mean_k, stddev_mul, 0.02);
      ASSERT_EQ(actual.size(), expected.size());
      EXPECT_GT(CountRemoved(expected), 10) << "the case must remove something";
      int differ = 0;
      for (size_t i = 0; i < expected.size(); ++i) differ += actual[i] != expected[i] ? 1 : 0;
      EXPECT_EQ(differ, 0) << "seed " << seed << " mean_k " << mean_k << " stddev " << stddev_mul;
    }
  }
}

TEST(StatisticalOutlierInliersTest, SameDecisionsAsPclOnASparse3dCloudWithDuplicates) {
  // Uniform in a 20 x 20 x 2 m box (the grid coarsens itself), a cluster and exact duplicates.
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  std::vector<Eigen::Vector3d> points;
  for (int i = 0; i < 1500; ++i) points.emplace_back(20 * unit(rng), 20 * unit(rng), 2 * unit(rng));
  for (int i = 0; i < 300; ++i) points.emplace_back(5 + 0.1 * unit(rng), 5 + 0.1 * unit(rng), 0.0);
  for (int i = 0; i < 50; ++i) points.push_back(points[i * 7]);
  for (const double cell : {0.02, 0.5, 5.0}) {
    const std::vector<char> expected = PclInliers(points, 10, 0.3);
    EXPECT_GT(CountRemoved(expected), 10);
    EXPECT_EQ(StatisticalOutlierInliers(points, 10, 0.3, cell), expected) << "cell " << cell;
  }
}

TEST(StatisticalOutlierInliersTest, TooFewPointsAreAllKept) {
  const std::vector<Eigen::Vector3d> points = {{0, 0, 0}, {1, 0, 0}, {0, 1, 5}};
  EXPECT_EQ(StatisticalOutlierInliers(points, 2, 0.1, 0.02), std::vector<char>(3, 1));
  EXPECT_EQ(StatisticalOutlierInliers(points, 0, 0.1, 0.02), std::vector<char>(3, 1));
  EXPECT_THROW(StatisticalOutlierInliers(points, 1, 0.1, 0.0), std::invalid_argument);
}

}  // namespace
}  // namespace pavemap
