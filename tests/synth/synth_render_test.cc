// The renderer against the scene's own truth: true surface points land where left and right
// agree (catches frame-convention and baseline-sign mistakes), depths lie on the heightfield,
// the kerb face is rendered, the true disparity explains the rendered pair, the texture has
// FAST corners everywhere, and the output does not depend on the thread count.

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <iostream>
#include <opencv2/core.hpp>
#include <opencv2/features2d.hpp>
#include <opencv2/imgproc.hpp>

#include "support/test_support.h"
#include "synth/synth.h"

namespace pavemap {
namespace {

double Sample(const cv::Mat& image, double u, double v) {
  const int u0 = static_cast<int>(std::floor(u));
  const int v0 = static_cast<int>(std::floor(v));
  const double fu = u - u0, fv = v - v0;
  auto at = [&](int r, int c) {
    return image.depth() == CV_8U ? static_cast<double>(image.at<uint8_t>(r, c))
                                  : static_cast<double>(image.at<float>(r, c));
  };
  return (1 - fv) * ((1 - fu) * at(v0, u0) + fu * at(v0, u0 + 1)) +
         fv * ((1 - fu) * at(v0 + 1, u0) + fu * at(v0 + 1, u0 + 1));
}

bool Inside(const cv::Mat& image, double u, double v, double margin) {
  return u >= margin && v >= margin && u < image.cols - 1 - margin && v < image.rows - 1 - margin;
}

SynthFlightOptions SmallFlight(int seed) {
  SynthFlightOptions options;
  options.seed = seed;
  options.duration_s = 2.0;
  return options;
}

TEST(SynthRender, TrueSurfacePointsArePhotoConsistent) {
  SynthWorld world(SmallFlight(3));
  const StereoRig& rig = world.rig();
  const Rigid3d world_from_left = world.WorldFromLeft(0.5);
  cv::Mat left, right, disparity;
  world.renderer().RenderIdealPair(world_from_left, &left, &right, &disparity);
  // A light blur so the comparison measures geometry, not bilinear aliasing of 1-px grains.
  cv::GaussianBlur(left, left, cv::Size(0, 0), 1.0);
  cv::GaussianBlur(right, right, cv::Size(0, 0), 1.0);
  const Rigid3d left_from_world = world_from_left.Inverse();
  const Eigen::Vector3d centre = world_from_left.translation;
  double error_true = 0.0, error_flipped = 0.0, error_no_baseline = 0.0;
  int count = 0;
  for (double dx = -3.0; dx <= 3.0; dx += 0.061) {
    for (double dy = -3.0; dy <= 3.0; dy += 0.059) {
      const double x = centre.x() + dx, y = centre.y() + dy;
      const Eigen::Vector3d point_in_world(x, y, world.SurfaceHeight(x, y));
      const Eigen::Vector3d projection = rig.ProjectStereo(left_from_world * point_in_world);
      const double u_l = projection.x(), v = projection.y(), u_r = projection.z();
      const double u_flipped = u_l + (u_l - u_r);  // right camera on the wrong side
      if (!Inside(left, u_l, v, 3) || !Inside(right, u_r, v, 3) ||
          !Inside(right, u_flipped, v, 3)) {
        continue;
      }
      const double l = Sample(left, u_l, v);
      error_true += std::abs(l - Sample(right, u_r, v));
      error_flipped += std::abs(l - Sample(right, u_flipped, v));
      error_no_baseline += std::abs(l - Sample(right, u_l, v));
      ++count;
    }
  }
  ASSERT_GT(count, 2000);
  error_true /= count;
  error_flipped /= count;
  error_no_baseline /= count;
  std::cout << "photo-consistency error: true " << error_true << ", flipped baseline "
            << error_flipped << ", zero baseline " << error_no_baseline << "\n";
  EXPECT_LT(error_true, 0.004);  // radiance units; asphalt ~0.25 with contrast ~0.1
  EXPECT_LT(error_true, 0.15 * error_flipped);
  EXPECT_LT(error_true, 0.15 * error_no_baseline);
}

TEST(SynthRender, DepthLiesOnTheHeightfield) {
  SynthWorld world(SmallFlight(4));
  const StereoRig& rig = world.rig();
  const Rigid3d world_from_left = world.WorldFromLeft(1.0);
  cv::Mat disparity;
  world.renderer().RenderIdealPair(world_from_left, nullptr, nullptr, &disparity);
  int on_surface = 0, total = 0;
  for (int v = 0; v < rig.height; v += 7) {
    for (int u = 0; u < rig.width; u += 7) {
      const float d = disparity.at<float>(v, u);
      ASSERT_GT(d, 0.0f);
      const Eigen::Vector3d p = world_from_left * rig.Backproject(u, v, d);
      ++total;
      if (std::abs(p.z() - world.SurfaceHeight(p.x(), p.y())) < 5e-4) ++on_surface;
    }
  }
  EXPECT_GT(on_surface, 0.995 * total);
  // Disparity ~ f b / height: 425 * 0.05 / ~3 m.
  const double centre_d = disparity.at<float>(rig.height / 2, rig.width / 2);
  EXPECT_GT(centre_d, 425 * 0.05 / 3.6);
  EXPECT_LT(centre_d, 425 * 0.05 / 2.4);
}

TEST(SynthRender, KerbFaceAndStep) {
  SynthFlightOptions options = SmallFlight(5);
  options.scene.kerb_fraction = 1.0;
  SynthWorld world(options);
  RoadScene& scene = world.scene();
  ASSERT_FALSE(scene.kerbs().empty());
  const KerbSegment& kerb = scene.kerbs().front();
  const double s = 0.5 * (kerb.s_begin_m + kerb.s_end_m);
  const double line = scene.kerb_line_d();
  // A camera 3 m above the road, 1 m to the road side of the kerb, looking straight down
  // with image x pointing to the right of the road (towards the kerb).
  const Eigen::Vector2d position = scene.EnuFromRoadCoordinates(s, line + 1.0);
  const RoadCoordinates rc = scene.Coordinates(position.x(), position.y());
  const double heading = scene.HeadingAt(rc.foot_x);
  const Eigen::Vector3d forward(std::cos(heading), std::sin(heading), 0.0);
  const Eigen::Vector3d right(std::sin(heading), -std::cos(heading), 0.0);
  Eigen::Matrix3d world_from_cam_rotation;
  world_from_cam_rotation.col(0) = right;
  world_from_cam_rotation.col(1) = -forward;
  world_from_cam_rotation.col(2) = Eigen::Vector3d(0, 0, -1);
  const Rigid3d world_from_left(Eigen::Quaterniond(world_from_cam_rotation),
                                Eigen::Vector3d(position.x(), position.y(),
                                                scene.BaseHeight(rc) + 3.0));
  cv::Mat radiance, disparity;
  world.renderer().RenderIdealPair(world_from_left, &radiance, nullptr, &disparity);
  const StereoRig& rig = world.rig();
  const int v = rig.height / 2;
  int face_pixels = 0;
  double road_z = 0.0, verge_z = 0.0;
  for (int u = 0; u < rig.width; ++u) {
    const Eigen::Vector3d p = world_from_left * rig.Backproject(u, v, disparity.at<float>(v, u));
    const RoadCoordinates prc = scene.Coordinates(p.x(), p.y());
    if (std::abs(prc.d - line) < 1e-3) {
      ++face_pixels;
      EXPECT_GT(p.z(), scene.BaseHeight(prc, -1) - 1e-3);
      EXPECT_LT(p.z(), scene.BaseHeight(prc, 1) + 1e-3);
    } else {
      EXPECT_NEAR(p.z(), scene.Height(p.x(), p.y()), 5e-4) << u;
    }
    if (std::abs(prc.d - (line + 0.05)) < 0.01) road_z = p.z();
    if (std::abs(prc.d - (line - 0.05)) < 0.01) verge_z = p.z();
  }
  // At 3 m a 12 cm face seen from 1 m to the side spans a few pixels.
  EXPECT_GE(face_pixels, 3);
  EXPECT_NEAR(verge_z - road_z, 0.12, 0.02);
}

TEST(SynthRender, TrueDisparityExplainsTheRenderedPair) {
  SynthWorld world(SmallFlight(6));
  cv::Mat left, right, disparity;
  world.RenderFrame(10, &left, &right, &disparity);
  ASSERT_EQ(left.type(), CV_8UC1);
  ASSERT_EQ(disparity.type(), CV_32FC1);
  // Warp the right image into the left with the true disparity (and with a 1-px error).
  cv::Mat map_x(disparity.size(), CV_32F), map_x_off(disparity.size(), CV_32F);
  cv::Mat map_y(disparity.size(), CV_32F);
  for (int v = 0; v < disparity.rows; ++v) {
    for (int u = 0; u < disparity.cols; ++u) {
      map_x.at<float>(v, u) = u - disparity.at<float>(v, u);
      map_x_off.at<float>(v, u) = u - disparity.at<float>(v, u) + 1.0f;
      map_y.at<float>(v, u) = static_cast<float>(v);
    }
  }
  cv::Mat left_f, right_f;
  left.convertTo(left_f, CV_32F);
  right.convertTo(right_f, CV_32F);
  cv::Mat warped, warped_off;
  cv::remap(right_f, warped, map_x, map_y, cv::INTER_LINEAR);
  cv::remap(right_f, warped_off, map_x_off, map_y, cv::INTER_LINEAR);
  const cv::Rect valid(20, 5, left.cols - 40, left.rows - 10);
  const double error = cv::mean(cv::abs(left_f(valid) - warped(valid)))[0];
  const double error_off = cv::mean(cv::abs(left_f(valid) - warped_off(valid)))[0];
  // Noise (~2.5 DN per image) and resampling leave a few DN; a 1-px error leaves much more.
  EXPECT_LT(error, 7.0);
  EXPECT_LT(error, 0.5 * error_off);
}

int MinFastCornersPerCell(const cv::Mat& image, int* cells) {
  std::vector<cv::KeyPoint> keypoints;
  cv::FAST(image, keypoints, 20, true);
  const int nx = image.cols / 64, ny = image.rows / 64;
  std::vector<int> counts(nx * ny, 0);
  for (const cv::KeyPoint& k : keypoints) {
    const int cx = static_cast<int>(k.pt.x) / 64, cy = static_cast<int>(k.pt.y) / 64;
    if (cx < nx && cy < ny) ++counts[cy * nx + cx];
  }
  *cells = nx * ny;
  return *std::min_element(counts.begin(), counts.end());
}

SynthFlightOptions RoadOnlyFlight(int seed) {
  // Centred over the road with no weave, so at 3 m every cell shows carriageway.
  SynthFlightOptions options = SmallFlight(seed);
  options.trajectory.weave_m = 0.0;
  options.trajectory.yaw_wander_deg = 0.0;
  options.trajectory.height_variation_m = 0.0;
  return options;
}

TEST(SynthTexture, ProceduralAsphaltHasFastCornersInEveryCell) {
  SynthWorld world(RoadOnlyFlight(7));
  cv::Mat left, right;
  world.RenderFrame(0, &left, &right, nullptr);
  int cells = 0;
  const int min_left = MinFastCornersPerCell(left, &cells);
  const int min_right = MinFastCornersPerCell(right, &cells);
  EXPECT_EQ(cells, 12 * 7);
  EXPECT_GE(min_left, 15);
  EXPECT_GE(min_right, 15);
}

TEST(SynthTexture, PhotoAsphaltHasFastCornersInEveryCell) {
  PAVEMAP_SKIP_WITHOUT_SHARED_DATA("textures/asphalt");
  SynthFlightOptions options = RoadOnlyFlight(8);
  options.scene.texture_dir = testing::SharedDataDir() + "/textures";
  SynthWorld world(options);
  cv::Mat left, right;
  world.RenderFrame(0, &left, &right, nullptr);
  int cells = 0;
  EXPECT_GE(MinFastCornersPerCell(left, &cells), 10);
  EXPECT_GE(MinFastCornersPerCell(right, &cells), 10);
}

TEST(SynthRender, IndependentOfThreadCount) {
  cv::Mat left_a, right_a, left_b, right_b, disparity_a, disparity_b;
  {
    SynthWorld world(SmallFlight(9));
    world.RenderFrame(3, &left_a, &right_a, &disparity_a);
  }
  const int threads = cv::getNumThreads();
  cv::setNumThreads(1);
  {
    SynthWorld world(SmallFlight(9));
    world.RenderFrame(3, &left_b, &right_b, &disparity_b);
  }
  cv::setNumThreads(threads);
  EXPECT_EQ(cv::norm(left_a, left_b, cv::NORM_INF), 0.0);
  EXPECT_EQ(cv::norm(right_a, right_b, cv::NORM_INF), 0.0);
  EXPECT_EQ(cv::norm(disparity_a, disparity_b, cv::NORM_INF), 0.0);
}

}  // namespace
}  // namespace pavemap
