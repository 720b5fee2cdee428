#include "stereo/ground_plane.h"

#include <gtest/gtest.h>

#include <random>

#include "stereo/plane_pair_renderer.h"

namespace pavemap {
namespace {

using testing::AngleDeg;
using testing::TiltedNormal;

// Samples of a plane seen by `rig`: Gaussian disparity noise, and a fraction of gross outliers
// (uniform disparities, as from mismatches or a car) with a fixed seed.
std::vector<DisparitySample> NoisyPlaneSamples(const StereoRig& rig, const Eigen::Vector3d& normal,
                                               double distance, double noise_px,
                                               double outlier_fraction, unsigned seed) {
  const Eigen::Vector3d k = DisparityCoefficientsFromPlane(normal, distance, rig);
  std::mt19937 random(seed);
  std::normal_distribution<double> noise(0.0, noise_px);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  std::vector<DisparitySample> samples;
  for (int v = 1; v < rig.height; v += 4) {
    for (int u = 1; u < rig.width; u += 4) {
      const double d = k(0) * u + k(1) * v + k(2);
      const double value = unit(random) < outlier_fraction ? 1.0 + 20.0 * unit(random)
                                                           : d + noise(random);
      samples.push_back({static_cast<float>(u), static_cast<float>(v), static_cast<float>(value)});
    }
  }
  return samples;
}

TEST(GroundPlaneTest, DisparityCoefficientsRoundTrip) {
  const StereoRig rig;
  const Eigen::Vector3d normal = TiltedNormal(12.0, -7.0);
  const Eigen::Vector3d k = DisparityCoefficientsFromPlane(normal, 3.2, rig);
  // A point on the plane projects to the disparity the coefficients predict.
  const Eigen::Vector3d ray((500 - rig.cx) / rig.fx, (100 - rig.cy) / rig.fy, 1.0);
  const Eigen::Vector3d point = ray * (-3.2 / normal.dot(ray));
  EXPECT_NEAR(k(0) * 500 + k(1) * 100 + k(2), rig.DisparityFromDepth(point.z()), 1e-9);
  Eigen::Vector3d back;
  double distance = 0.0;
  ASSERT_TRUE(PlaneFromDisparityCoefficients(k, rig, &back, &distance));
  EXPECT_LT((back - normal).norm(), 1e-12);
  EXPECT_NEAR(distance, 3.2, 1e-12);
}

// Noise of 0.1 px (SGBM sub-pixel level) with 30 % gross outliers: the normal is recovered
// within 0.3 degrees and the outliers are rejected.
TEST(GroundPlaneTest, DisparityFitRecoversNormalWithNoiseAndOutliers) {
  const StereoRig rig;
  StereoOptions options;
  options.min_inlier_ratio = 0.6;
  for (const Eigen::Vector3d& normal : {TiltedNormal(0, 0), TiltedNormal(15, 5), TiltedNormal(-8, 20)}) {
    const auto samples = NoisyPlaneSamples(rig, normal, 3.0, 0.1, 0.3, 11);
    const GroundPlane plane = FitGroundPlane(samples, rig, options);
    ASSERT_TRUE(plane.valid) << plane.invalid_reason;
    EXPECT_LT(AngleDeg(plane.normal_in_cam, normal), 0.3);
    EXPECT_NEAR(plane.distance_m, 3.0, 0.03);
    EXPECT_NEAR(plane.inlier_ratio, 0.7, 0.03);
    EXPECT_NEAR(plane.rms_px, 0.1, 0.02);
    // Oriented toward the camera, which looks along +z.
    EXPECT_LT(plane.normal_in_cam.dot(Eigen::Vector3d(0, 0, 1)), 0.0);
  }
}

TEST(GroundPlaneTest, MetricFitRecoversNormalWithNoiseAndOutliers) {
  const StereoRig rig;
  StereoOptions options;
  options.plane_space = PlaneFitSpace::kMetric;
  options.ransac_threshold = 0.1;  // metres: 0.1 px at 7 px disparity is ~4 cm of depth
  options.min_inlier_ratio = 0.6;
  const Eigen::Vector3d normal = TiltedNormal(10, -10);
  const auto samples = NoisyPlaneSamples(rig, normal, 3.0, 0.1, 0.3, 5);
  const GroundPlane plane = FitGroundPlane(samples, rig, options);
  ASSERT_TRUE(plane.valid) << plane.invalid_reason;
  EXPECT_LT(AngleDeg(plane.normal_in_cam, normal), 1.0);
  EXPECT_NEAR(plane.distance_m, 3.0, 0.05);
}

TEST(GroundPlaneTest, PointFitRecoversNormalWithNoiseAndOutliers) {
  std::mt19937 random(2);
  std::normal_distribution<double> noise(0.0, 0.01);
  std::uniform_real_distribution<double> unit(-1.0, 1.0);
  const Eigen::Vector3d normal = TiltedNormal(20, 10);
  const double distance = 2.5;
  const Eigen::Vector3d e0 = normal.cross(Eigen::Vector3d::UnitX()).normalized();
  const Eigen::Vector3d e1 = normal.cross(e0);
  std::vector<Eigen::Vector3d> points;
  for (int i = 0; i < 3000; ++i) {
    if (i % 10 < 3) {
      points.push_back(Eigen::Vector3d(unit(random), unit(random), 2.5 + unit(random)));
    } else {
      points.push_back(-distance * normal + 1.5 * unit(random) * e0 + 1.5 * unit(random) * e1 +
                       noise(random) * normal);
    }
  }
  StereoOptions options;
  options.ransac_threshold = 0.03;
  options.min_inlier_ratio = 0.6;
  const GroundPlane plane = FitGroundPlaneToPoints(points, options);
  ASSERT_TRUE(plane.valid) << plane.invalid_reason;
  EXPECT_LT(AngleDeg(plane.normal_in_cam, normal), 0.2);
  EXPECT_NEAR(plane.distance_m, distance, 0.005);
  EXPECT_NEAR(plane.rms_m, 0.01, 0.002);
  EXPECT_NEAR(plane.SignedDistance(-distance * normal + 0.1 * normal), 0.1, 1e-3);
}

// A kerb or car: two surfaces of equal share. The plane is reported but flagged invalid.
TEST(GroundPlaneTest, NonPlanarSceneIsInvalid) {
  const StereoRig rig;
  const StereoOptions options;
  const Eigen::Vector3d k = DisparityCoefficientsFromPlane(TiltedNormal(0, 0), 3.0, rig);
  std::vector<DisparitySample> samples;
  for (int v = 1; v < rig.height; v += 4) {
    for (int u = 1; u < rig.width; u += 4) {
      // Right half of the image is 0.6 m closer (a car roof).
      const double d = u < rig.width / 2 ? k(2) : rig.DisparityFromDepth(2.4);
      samples.push_back({static_cast<float>(u), static_cast<float>(v), static_cast<float>(d)});
    }
  }
  const GroundPlane plane = FitGroundPlane(samples, rig, options);
  EXPECT_FALSE(plane.valid);
  EXPECT_NE(plane.invalid_reason.find("not planar"), std::string::npos) << plane.invalid_reason;
}

TEST(GroundPlaneTest, TooFewSamplesIsInvalid) {
  const StereoRig rig;
  std::vector<DisparitySample> samples = {{10, 10, 7}, {20, 10, 7}, {10, 20, 7}};
  const GroundPlane plane = FitGroundPlane(samples, rig, StereoOptions());
  EXPECT_FALSE(plane.valid);
  EXPECT_NE(plane.invalid_reason.find("too few"), std::string::npos);
}

TEST(GroundPlaneTest, LowValidRatioIsInvalid) {
  const StereoRig rig;
  const auto samples = NoisyPlaneSamples(rig, TiltedNormal(0, 0), 3.0, 0.05, 0.0, 1);
  const GroundPlane plane = FitGroundPlane(samples, rig, StereoOptions(), 0.05);
  EXPECT_FALSE(plane.valid);
  EXPECT_NE(plane.invalid_reason.find("valid-pixel ratio"), std::string::npos);
}

TEST(GroundPlaneTest, DeterministicForSeed) {
  const StereoRig rig;
  const auto samples = NoisyPlaneSamples(rig, TiltedNormal(5, 5), 3.0, 0.2, 0.3, 9);
  const GroundPlane a = FitGroundPlane(samples, rig, StereoOptions());
  const GroundPlane b = FitGroundPlane(samples, rig, StereoOptions());
  EXPECT_EQ(a.normal_in_cam, b.normal_in_cam);
  EXPECT_EQ(a.num_inliers, b.num_inliers);
}

TEST(GroundPlaneTest, DownsampledRigProjectsConsistently) {
  const StereoRig rig;
  const StereoRig small = DownsampleRig(rig, 2);
  const Eigen::Vector3d point(0.3, -0.2, 3.0);
  const Eigen::Vector3d full = rig.ProjectStereo(point);
  const Eigen::Vector3d half = small.ProjectStereo(point);
  // Small pixel j covers full pixels 2j and 2j+1, centred at 2j + 0.5.
  EXPECT_NEAR(2.0 * half.x() + 0.5, full.x(), 1e-9);
  EXPECT_NEAR(2.0 * half.y() + 0.5, full.y(), 1e-9);
}

}  // namespace
}  // namespace pavemap
