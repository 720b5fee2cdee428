#include "features/orb_extractor.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <nlohmann/json.hpp>
#include <opencv2/features2d.hpp>
#include <opencv2/imgproc.hpp>
#include <stdexcept>

#include "core/json_fields.h"

namespace pavemap {
namespace {

constexpr int kPatchSize = 31;
constexpr int kHalfPatch = kPatchSize / 2;
// cv::ORB drops keypoints within its edge threshold of the border; we keep ours further in
// so that it never drops one and the descriptor rows stay aligned with our keypoints.
constexpr int kOrbEdgeThreshold = 19;
constexpr int kBorder = kOrbEdgeThreshold + 1;

float IntensityCentroidAngle(const cv::Mat& image, const cv::Point2f& point,
                             const std::vector<int>& circle_extent) {
  const int cx = cvRound(point.x);
  const int cy = cvRound(point.y);
  const int step = static_cast<int>(image.step1());
  const uchar* center = image.ptr<uchar>(cy) + cx;
  int m01 = 0;
  int m10 = 0;
  for (int u = -kHalfPatch; u <= kHalfPatch; ++u) m10 += u * center[u];
  for (int v = 1; v <= kHalfPatch; ++v) {
    int v_sum = 0;
    const int d = circle_extent[v];
    for (int u = -d; u <= d; ++u) {
      const int above = center[u - v * step];
      const int below = center[u + v * step];
      v_sum += below - above;
      m10 += u * (below + above);
    }
    m01 += v * v_sum;
  }
  float angle = cv::fastAtan2(static_cast<float>(m01), static_cast<float>(m10));
  return angle;
}

void RequireAtLeast(const char* field, double value, double minimum) {
  if (!(value >= minimum)) {
    throw std::invalid_argument(std::string("field '") + field + "': expected >= " +
                                std::to_string(minimum) + ", got " + std::to_string(value));
  }
}

}  // namespace

void FeatureOptions::Check() const {
  RequireAtLeast("num_levels", num_levels, 1);
  if (num_levels > 8) throw std::invalid_argument("field 'num_levels': expected <= 8");
  RequireAtLeast("scale_factor", scale_factor, 1.01);
  if (scale_factor > 2.0) throw std::invalid_argument("field 'scale_factor': expected <= 2");
  RequireAtLeast("max_features", max_features, 10);
  RequireAtLeast("fast_threshold", fast_threshold, 1);
  RequireAtLeast("min_fast_threshold", min_fast_threshold, 1);
  if (fast_threshold > 255) throw std::invalid_argument("field 'fast_threshold': expected <= 255");
  RequireAtLeast("cell_size_px", cell_size_px, 8);
}

nlohmann::ordered_json FeatureOptionsToJson(const FeatureOptions& options) {
  nlohmann::ordered_json j;
  j["num_levels"] = options.num_levels;
  j["scale_factor"] = options.scale_factor;
  j["max_features"] = options.max_features;
  j["fast_threshold"] = options.fast_threshold;
  j["min_fast_threshold"] = options.min_fast_threshold;
  j["cell_size_px"] = options.cell_size_px;
  j["rotation_invariant"] = options.rotation_invariant;
  return j;
}

void FeatureOptionsFromJson(const nlohmann::json& json, const std::string& context,
                            FeatureOptions* options) {
  JsonObjectReader reader(json, context);
  reader.Read("num_levels", &options->num_levels);
  reader.Read("scale_factor", &options->scale_factor);
  reader.Read("max_features", &options->max_features);
  reader.Read("fast_threshold", &options->fast_threshold);
  reader.Read("min_fast_threshold", &options->min_fast_threshold);
  reader.Read("cell_size_px", &options->cell_size_px);
  reader.Read("rotation_invariant", &options->rotation_invariant);
  reader.Finish();
}

int DescriptorDistance(const unsigned char* a, const unsigned char* b) {
  int distance = 0;
  for (int i = 0; i < 32; i += 8) {
    uint64_t x;
    uint64_t y;
    std::memcpy(&x, a + i, 8);
    std::memcpy(&y, b + i, 8);
    distance += __builtin_popcountll(x ^ y);
  }
  return distance;
}

OrbExtractor::OrbExtractor(const FeatureOptions& options) : options_(options) {
  options_.Check();
  // Share the features among the levels in proportion to their area, as ORB-SLAM does.
  const double inverse_area = 1.0 / (options_.scale_factor * options_.scale_factor);
  double weight_sum = 0.0;
  for (int level = 0; level < options_.num_levels; ++level) weight_sum += std::pow(inverse_area, level);
  int assigned = 0;
  for (int level = 0; level < options_.num_levels; ++level) {
    int count = (level + 1 == options_.num_levels)
                    ? options_.max_features - assigned
                    : cvRound(options_.max_features * std::pow(inverse_area, level) / weight_sum);
    count = std::max(count, 0);
    features_per_level_.push_back(count);
    assigned += count;
  }
  circle_extent_.resize(kHalfPatch + 1);
  for (int v = 0; v <= kHalfPatch; ++v) {
    circle_extent_[v] = cvFloor(std::sqrt(kHalfPatch * kHalfPatch - v * v + 0.0) + 1e-9);
  }
}

void OrbExtractor::Extract(const cv::Mat& gray, FeatureSet* features) const {
  CV_Assert(gray.type() == CV_8UC1);
  features->keypoints.clear();
  features->pyramid.assign(options_.num_levels, cv::Mat());
  features->level_scale.assign(options_.num_levels, 1.0);
  features->level_pixel_scale.assign(options_.num_levels, cv::Vec2d(1.0, 1.0));
  std::vector<cv::Mat> level_descriptors;
  features->pyramid[0] = gray;
  for (int level = 1; level < options_.num_levels; ++level) {
    const double scale = std::pow(options_.scale_factor, level);
    const cv::Size size(cvRound(gray.cols / scale), cvRound(gray.rows / scale));
    cv::resize(features->pyramid[level - 1], features->pyramid[level], size, 0, 0,
               cv::INTER_LINEAR);
    features->level_scale[level] = scale;
    features->level_pixel_scale[level] = cv::Vec2d(static_cast<double>(gray.cols) / size.width,
                                                   static_cast<double>(gray.rows) / size.height);
  }

  cv::Ptr<cv::ORB> orb = cv::ORB::create(options_.max_features, 1.2f, 1, kOrbEdgeThreshold, 0, 2,
                                         cv::ORB::FAST_SCORE, kPatchSize, options_.fast_threshold);
  for (int level = 0; level < options_.num_levels; ++level) {
    const cv::Mat& image = features->pyramid[level];
    const int wanted = features_per_level_[level];
    if (wanted <= 0 || image.cols <= 2 * kBorder || image.rows <= 2 * kBorder) continue;
    // Per-thread buffers kept from call to call (several threads extract at once): the corner
    // list and the cells' member lists are refilled, not reallocated, for every level and frame.
    thread_local std::vector<cv::KeyPoint> corners;
    thread_local std::vector<std::vector<int>> cell_pool;
    cv::FAST(image, corners, options_.fast_threshold, true);

    // Bucket the corners by grid cell, strongest first within each cell.
    const int cell = options_.cell_size_px;
    const int grid_cols = (image.cols - 2 * kBorder + cell - 1) / cell;
    const int grid_rows = (image.rows - 2 * kBorder + cell - 1) / cell;
    const size_t num_cells = static_cast<size_t>(grid_cols) * grid_rows;
    if (cell_pool.size() < num_cells) cell_pool.resize(num_cells);
    std::vector<int>* const cells = cell_pool.data();
    for (size_t c = 0; c < num_cells; ++c) cells[c].clear();
    for (int i = 0; i < static_cast<int>(corners.size()); ++i) {
      const cv::Point2f& p = corners[i].pt;
      if (p.x < kBorder || p.y < kBorder || p.x >= image.cols - kBorder ||
          p.y >= image.rows - kBorder) {
        continue;
      }
      const int gx = std::min(grid_cols - 1, static_cast<int>((p.x - kBorder) / cell));
      const int gy = std::min(grid_rows - 1, static_cast<int>((p.y - kBorder) / cell));
      cells[gy * grid_cols + gx].push_back(i);
    }
    // Only the first few ranks of a cell can ever be taken.
    const size_t max_rank = static_cast<size_t>(wanted / std::max<size_t>(1, num_cells)) * 3 + 3;
    // Cells without a corner at the main threshold try again at the minimum one (shadows,
    // smooth patches), so that coverage holds in weak texture too.
    if (options_.min_fast_threshold < options_.fast_threshold) {
      for (int gy = 0; gy < grid_rows; ++gy) {
        for (int gx = 0; gx < grid_cols; ++gx) {
          std::vector<int>& members = cells[gy * grid_cols + gx];
          if (!members.empty()) continue;
          const int x0 = kBorder + gx * cell;
          const int y0 = kBorder + gy * cell;
          const int x1 = std::min(image.cols - kBorder, x0 + cell);
          const int y1 = std::min(image.rows - kBorder, y0 + cell);
          // FAST needs 3 pixels of context around each tested pixel.
          const cv::Rect roi(x0 - 3, y0 - 3, x1 - x0 + 6, y1 - y0 + 6);
          std::vector<cv::KeyPoint> weak;
          cv::FAST(image(roi), weak, options_.min_fast_threshold, true);
          for (cv::KeyPoint& keypoint : weak) {
            keypoint.pt.x += roi.x;
            keypoint.pt.y += roi.y;
            if (keypoint.pt.x < x0 || keypoint.pt.y < y0 || keypoint.pt.x >= x1 ||
                keypoint.pt.y >= y1) {
              continue;
            }
            members.push_back(static_cast<int>(corners.size()));
            corners.push_back(keypoint);
          }
        }
      }
    }
    for (size_t c = 0; c < num_cells; ++c) {
      std::vector<int>& members = cells[c];
      const size_t keep = std::min(max_rank, members.size());
      std::partial_sort(members.begin(), members.begin() + keep, members.end(), [&](int a, int b) {
        if (corners[a].response != corners[b].response) {
          return corners[a].response > corners[b].response;
        }
        return a < b;  // deterministic ties
      });
      members.resize(keep);
    }
    // Round robin over the cells: the r-th strongest corner of every cell before any
    // cell's (r+1)-th, so that coverage wins over raw strength.
    std::vector<cv::KeyPoint> selected;
    selected.reserve(wanted);
    for (size_t rank = 0; static_cast<int>(selected.size()) < wanted; ++rank) {
      std::vector<int> candidates;
      for (size_t c = 0; c < num_cells; ++c) {
        if (rank < cells[c].size()) candidates.push_back(cells[c][rank]);
      }
      if (candidates.empty()) break;
      const int room = wanted - static_cast<int>(selected.size());
      if (static_cast<int>(candidates.size()) > room) {
        std::stable_sort(candidates.begin(), candidates.end(), [&](int a, int b) {
          return corners[a].response > corners[b].response;
        });
        candidates.resize(room);
      }
      for (int index : candidates) selected.push_back(corners[index]);
    }
    for (int i = 0; i < static_cast<int>(selected.size()); ++i) {
      cv::KeyPoint& keypoint = selected[i];
      keypoint.octave = 0;
      keypoint.class_id = i;
      keypoint.size = kPatchSize;
      keypoint.angle = options_.rotation_invariant
                           ? IntensityCentroidAngle(image, keypoint.pt, circle_extent_)
                           : 0.0f;
    }
    cv::Mat descriptors;
    orb->compute(image, selected, descriptors);
    const double scale = features->level_scale[level];
    for (int i = 0; i < static_cast<int>(selected.size()); ++i) {
      cv::KeyPoint keypoint = selected[i];
      keypoint.pt = features->LevelToImage(level, keypoint.pt);
      keypoint.octave = level;
      keypoint.size = static_cast<float>(kPatchSize * scale);
      features->keypoints.push_back(keypoint);
    }
    if (!descriptors.empty()) level_descriptors.push_back(descriptors);
  }
  if (level_descriptors.empty()) {
    features->descriptors = cv::Mat(0, 32, CV_8UC1);
  } else {
    cv::vconcat(level_descriptors, features->descriptors);
  }
  CV_Assert(features->descriptors.rows == static_cast<int>(features->keypoints.size()));
}

}  // namespace pavemap
