#include "features/orb_extractor.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "core/error.h"
#include "features/textured_plane_world.h"

namespace pavemap {
namespace {

class OrbExtractorTest : public ::testing::Test {
 protected:
  void SetUp() override {
    testing::TexturedPlaneWorld world(rig_, 7);
    world.Render(testing::NadirCamFromScene(0.0, 0.0, 3.0), &left_, &right_);
  }
  StereoRig rig_;
  cv::Mat left_;
  cv::Mat right_;
};

TEST_F(OrbExtractorTest, FillsTheBudgetAndCoversTheImage) {
  FeatureOptions options;
  OrbExtractor extractor(options);
  FeatureSet features;
  extractor.Extract(left_, &features);
  EXPECT_GE(features.size(), 0.9 * options.max_features);
  EXPECT_LE(features.size(), options.max_features);
  ASSERT_EQ(features.descriptors.rows, features.size());
  EXPECT_EQ(features.descriptors.cols, 32);
  // Every 100x100 cell inside the ORB border holds features (bucketing, not clustering).
  const int cell = 100;
  int empty = 0;
  int cells = 0;
  for (int y = 25; y + cell <= rig_.height - 25; y += cell) {
    for (int x = 25; x + cell <= rig_.width - 25; x += cell) {
      ++cells;
      int count = 0;
      for (const cv::KeyPoint& k : features.keypoints) {
        if (k.pt.x >= x && k.pt.x < x + cell && k.pt.y >= y && k.pt.y < y + cell) ++count;
      }
      if (count < 5) ++empty;
    }
  }
  EXPECT_GT(cells, 20);
  EXPECT_EQ(empty, 0);
  // Every pyramid level contributes, with keypoints in level-0 coordinates.
  std::vector<int> per_level(options.num_levels, 0);
  for (const cv::KeyPoint& k : features.keypoints) {
    ASSERT_GE(k.octave, 0);
    ASSERT_LT(k.octave, options.num_levels);
    ++per_level[k.octave];
    EXPECT_GE(k.pt.x, 0);
    EXPECT_LT(k.pt.x, rig_.width);
  }
  for (int count : per_level) EXPECT_GT(count, 30);
}

TEST_F(OrbExtractorTest, IsDeterministic) {
  OrbExtractor extractor{FeatureOptions{}};
  FeatureSet a;
  FeatureSet b;
  extractor.Extract(left_, &a);
  extractor.Extract(left_, &b);
  ASSERT_EQ(a.size(), b.size());
  for (int i = 0; i < a.size(); ++i) {
    EXPECT_EQ(a.keypoints[i].pt, b.keypoints[i].pt);
  }
  EXPECT_EQ(cv::norm(a.descriptors, b.descriptors, cv::NORM_HAMMING), 0.0);
}

// The level images are resized to rounded sizes (824 x 449 -> 687 x 374 at 1.2), so a level
// pixel is not scale_factor^level full-resolution pixels wide. Ramp images x(u, v) = u and
// y(u, v) = v resized through the same sizes hold, at each level pixel, the full-resolution
// coordinates of its centre (linear interpolation of a linear function is exact):
// LevelToImage must give them, ImageToLevel must invert it, and the keypoints must have been
// placed with it. The nominal x · 1.2^level is up to 0.4 px off at the image's far edge.
TEST_F(OrbExtractorTest, LevelCoordinatesAreThoseOfTheResizedPixels) {
  FeatureOptions options;
  OrbExtractor extractor(options);
  FeatureSet features;
  extractor.Extract(left_, &features);
  ASSERT_EQ(static_cast<int>(features.level_pixel_scale.size()), options.num_levels);
  cv::Mat ramp_x(left_.size(), CV_64FC1);
  cv::Mat ramp_y(left_.size(), CV_64FC1);
  for (int v = 0; v < left_.rows; ++v) {
    for (int u = 0; u < left_.cols; ++u) {
      ramp_x.at<double>(v, u) = u;
      ramp_y.at<double>(v, u) = v;
    }
  }
  double largest_nominal_error = 0.0;
  for (int level = 1; level < options.num_levels; ++level) {
    const cv::Size size = features.pyramid[level].size();
    cv::resize(ramp_x, ramp_x, size, 0, 0, cv::INTER_LINEAR);
    cv::resize(ramp_y, ramp_y, size, 0, 0, cv::INTER_LINEAR);
    // Inside the border, where the interpolation never clamps (cv::resize weighs in float).
    for (int v = 2; v < size.height - 2; ++v) {
      for (int u = 2; u < size.width - 2; ++u) {
        const cv::Point2d image = features.LevelToImage(level, cv::Point2d(u, v));
        ASSERT_NEAR(image.x, ramp_x.at<double>(v, u), 1e-4) << level << " " << u << " " << v;
        ASSERT_NEAR(image.y, ramp_y.at<double>(v, u), 1e-4) << level << " " << u << " " << v;
        const cv::Point2d back = features.ImageToLevel(level, image);
        ASSERT_NEAR(back.x, u, 1e-9);
        ASSERT_NEAR(back.y, v, 1e-9);
        const double nominal_x = u * features.level_scale[level];
        largest_nominal_error =
            std::max(largest_nominal_error, std::abs(nominal_x - ramp_x.at<double>(v, u)));
      }
    }
  }
  EXPECT_GT(largest_nominal_error, 0.2);  // what the nominal scale would have got wrong
  // FAST corners lie on whole level pixels: every keypoint is one's image.
  for (const cv::KeyPoint& keypoint : features.keypoints) {
    const cv::Point2d at_level = features.ImageToLevel(keypoint.octave, keypoint.pt);
    EXPECT_NEAR(at_level.x, std::round(at_level.x), 1e-3) << keypoint.octave;
    EXPECT_NEAR(at_level.y, std::round(at_level.y), 1e-3) << keypoint.octave;
  }
}

TEST_F(OrbExtractorTest, SamePointInTheOtherViewHasACloseDescriptor) {
  // The right image is the left one shifted by the disparity (~7 px at 3 m): the left
  // feature's nearest right feature on the same row should carry a near-identical descriptor.
  OrbExtractor extractor{FeatureOptions{}};
  FeatureSet left;
  FeatureSet right;
  extractor.Extract(left_, &left);
  extractor.Extract(right_, &right);
  const double disparity = rig_.DisparityFromDepth(3.0);
  int close = 0;
  int compared = 0;
  for (int i = 0; i < left.size(); ++i) {
    for (int j = 0; j < right.size(); ++j) {
      if (right.keypoints[j].octave != left.keypoints[i].octave) continue;
      if (std::abs(right.keypoints[j].pt.y - left.keypoints[i].pt.y) > 0.5) continue;
      if (std::abs(right.keypoints[j].pt.x + disparity - left.keypoints[i].pt.x) > 0.5) continue;
      ++compared;
      if (DescriptorDistance(left.descriptors.ptr<unsigned char>(i),
                             right.descriptors.ptr<unsigned char>(j)) < 40) {
        ++close;
      }
    }
  }
  ASSERT_GT(compared, 100);
  EXPECT_GT(close, 0.8 * compared);
}

TEST(DescriptorDistanceTest, CountsDifferingBits) {
  unsigned char a[32] = {0};
  unsigned char b[32] = {0};
  EXPECT_EQ(DescriptorDistance(a, b), 0);
  b[0] = 0xFF;
  b[31] = 0x01;
  b[17] = 0x10;
  EXPECT_EQ(DescriptorDistance(a, b), 10);
}

TEST(FeatureOptionsTest, JsonRoundTripAndUnknownKey) {
  FeatureOptions options;
  options.max_features = 777;
  options.rotation_invariant = false;
  FeatureOptions read;
  FeatureOptionsFromJson(nlohmann::json::parse(FeatureOptionsToJson(options).dump()), "test",
                         &read);
  EXPECT_EQ(read.max_features, 777);
  EXPECT_FALSE(read.rotation_invariant);
  nlohmann::json bad = {{"max_featurs", 3}};
  EXPECT_THROW(FeatureOptionsFromJson(bad, "test", &read), InputError);
  options.scale_factor = 0.5;
  EXPECT_THROW(options.Check(), std::invalid_argument);
}

}  // namespace
}  // namespace pavemap
