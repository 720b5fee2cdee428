#pragma once

// FAST corners with ORB descriptors over an image pyramid, bucketed on a grid so that the
// features cover the whole image (a road image has strong corners only where the lane
// markings are; without bucketing they would take every feature).

#include <nlohmann/json_fwd.hpp>

#include <opencv2/core/mat.hpp>
#include <opencv2/core/types.hpp>
#include <string>
#include <vector>

namespace pavemap {

struct FeatureOptions {
  // Pyramid levels (1 = full resolution only) and the scale between consecutive levels.
  int num_levels = 4;
  double scale_factor = 1.2;
  // Features wanted over all levels; level l gets a share proportional to its area. 2000,
  // ORB-SLAM2's stereo setting for KITTI's similar pixel count: on twelve 30 s benchmark
  // stretches the VO + BA keyframes' RMS error fell from 1.38 to 0.88 cm vertically and from
  // 1.20 to 0.86 cm horizontally (means) against 1200, the 3-D error lower on 11 of 12, for
  // about 23 % more time end to end (results/vo_features.md).
  int max_features = 2000;
  // FAST threshold (intensity difference); grid cells with no corner at it are searched again
  // at the minimum threshold (as ORB-SLAM does), so weak texture still gets features.
  int fast_threshold = 20;
  int min_fast_threshold = 7;
  // Bucketing grid cell, in pixels of each level's image.
  int cell_size_px = 40;
  // Compute the intensity-centroid orientation (rotation-invariant ORB). Off gives upright
  // BRIEF, which is more distinctive when consecutive frames barely rotate.
  bool rotation_invariant = true;

  // Throws std::invalid_argument naming the field.
  void Check() const;
};

nlohmann::ordered_json FeatureOptionsToJson(const FeatureOptions& options);
// `context` names the source for messages; unknown keys are InputErrors.
void FeatureOptionsFromJson(const nlohmann::json& json, const std::string& context,
                            FeatureOptions* options);

// The features of one image. Keypoints are in full-resolution pixel coordinates with
// `octave` = pyramid level and `size` = 31 · scale; descriptors are one 32-byte row each.
struct FeatureSet {
  std::vector<cv::KeyPoint> keypoints;
  cv::Mat descriptors;            // CV_8UC1, keypoints.size() x 32
  std::vector<cv::Mat> pyramid;   // the level images (level 0 = the input), for refinement
  std::vector<double> level_scale;  // scale_factor^level: for tolerances and weights
  // Full-resolution pixels per pixel of each level along x and y, W / w_l and H / h_l. The level
  // sizes are rounded (824 / 1.2 = 686.7 -> 687 columns), so these differ from level_scale by
  // up to 0.1 %: at the far edge of the image that is 0.4 px, and on a disparity as much.
  std::vector<cv::Vec2d> level_pixel_scale;

  // Full-resolution coordinates of a point given in `level`'s pixels, and back. cv::resize
  // (INTER_LINEAR) keeps the outer corner of the pixel grid: x + 0.5 = (x_l + 0.5) · W / w_l.
  cv::Point2d LevelToImage(int level, const cv::Point2d& level_point) const {
    const cv::Vec2d& scale = level_pixel_scale[level];
    return {(level_point.x + 0.5) * scale[0] - 0.5, (level_point.y + 0.5) * scale[1] - 0.5};
  }
  cv::Point2d ImageToLevel(int level, const cv::Point2d& image_point) const {
    const cv::Vec2d& scale = level_pixel_scale[level];
    return {(image_point.x + 0.5) / scale[0] - 0.5, (image_point.y + 0.5) / scale[1] - 0.5};
  }

  int size() const { return static_cast<int>(keypoints.size()); }
};

class OrbExtractor {
 public:
  explicit OrbExtractor(const FeatureOptions& options);

  // `gray` is CV_8UC1. Deterministic for a given image.
  void Extract(const cv::Mat& gray, FeatureSet* features) const;

  const FeatureOptions& options() const { return options_; }

 private:
  FeatureOptions options_;
  std::vector<int> features_per_level_;
  std::vector<int> circle_extent_;  // half-width of each row of the orientation patch
};

// Hamming distance of two 32-byte ORB descriptors.
int DescriptorDistance(const unsigned char* a, const unsigned char* b);

}  // namespace pavemap
