#include "features/stereo_matcher.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>
#include <nlohmann/json.hpp>
#include <opencv2/imgproc.hpp>
#include <stdexcept>

#include "core/json_fields.h"
#include "stereo/spline_rows.h"

namespace pavemap {
namespace {

void RequirePositive(const char* field, double value) {
  if (!(value > 0.0) || !std::isfinite(value)) {
    throw std::invalid_argument(std::string("field '") + field +
                                "': expected a positive number, got " + std::to_string(value));
  }
}

// Zero-mean normalised cross-correlation of the left patch around (ul, vl) with the right
// patch around (ur, vl), both at one pyramid level: invariant to gain and offset between the
// cameras, and near 1 only at the true position, which a wrong prior cannot fake.
struct PatchStats {
  float mean = 0.0f;
  float inverse_norm = 0.0f;  // 1 / sqrt(Σ (x − mean)²), 0 for a flat patch
};

PatchStats ComputePatchStats(const cv::Mat& image, int u, int v, int half) {
  float sum = 0.0f;
  float sum_squares = 0.0f;
  for (int dv = -half; dv <= half; ++dv) {
    const uchar* row = image.ptr<uchar>(v + dv);
    for (int du = -half; du <= half; ++du) {
      const float x = row[u + du];
      sum += x;
      sum_squares += x * x;
    }
  }
  const float n = static_cast<float>((2 * half + 1) * (2 * half + 1));
  PatchStats stats;
  stats.mean = sum / n;
  const float variance_sum = sum_squares - sum * sum / n;
  stats.inverse_norm = variance_sum > 1e-3f ? 1.0f / std::sqrt(variance_sum) : 0.0f;
  return stats;
}

// ZNCC of the left patch around (ul, vl) with the right patches around (ur_first + i, vl),
// i = 0 .. n-1 (n <= 32), into scores[i]; -1 when either patch is flat. Each position's sums
// are accumulated in the same order as for that position alone, but the n independent sums
// advance together, so the CPU overlaps their additions instead of waiting on one at a time
// (the same bits as one position after the other; BM_MatchStereo 1.5 -> 1.1 ms CPU).
void ZnccRange(const cv::Mat& left, const cv::Mat& right, int ul, int vl, int ur_first, int n,
               int half, const PatchStats& left_stats, float* scores) {
  float sum[32] = {};
  float sum_squares[32] = {};
  for (int dv = -half; dv <= half; ++dv) {
    const uchar* row = right.ptr<uchar>(vl + dv) + ur_first;
    for (int du = -half; du <= half; ++du) {
      for (int i = 0; i < n; ++i) {
        const float x = row[i + du];
        sum[i] += x;
        sum_squares[i] += x * x;
      }
    }
  }
  const float count = static_cast<float>((2 * half + 1) * (2 * half + 1));
  PatchStats right_stats[32];
  for (int i = 0; i < n; ++i) {
    right_stats[i].mean = sum[i] / count;
    const float variance_sum = sum_squares[i] - sum[i] * sum[i] / count;
    right_stats[i].inverse_norm = variance_sum > 1e-3f ? 1.0f / std::sqrt(variance_sum) : 0.0f;
  }
  float cross[32] = {};
  for (int dv = -half; dv <= half; ++dv) {
    const uchar* left_row = left.ptr<uchar>(vl + dv);
    const uchar* right_row = right.ptr<uchar>(vl + dv) + ur_first;
    for (int du = -half; du <= half; ++du) {
      const float centred_left = left_row[ul + du] - left_stats.mean;
      for (int i = 0; i < n; ++i) {
        cross[i] += centred_left * (right_row[i + du] - right_stats[i].mean);
      }
    }
  }
  for (int i = 0; i < n; ++i) {
    scores[i] = left_stats.inverse_norm == 0.0f || right_stats[i].inverse_norm == 0.0f
                    ? -1.0f
                    : cross[i] * left_stats.inverse_norm * right_stats[i].inverse_norm;
  }
}

// Zncc with the right patch sampled half a pixel further right, (R[x] + R[x + 1]) / 2.
float ZnccHalfPixel(const cv::Mat& left, const cv::Mat& right, int ul, int vl, int ur, int half,
                    const PatchStats& left_stats) {
  if (left_stats.inverse_norm == 0.0f) return -1.0f;
  float sum = 0.0f;
  float sum_squares = 0.0f;
  float cross = 0.0f;
  for (int dv = -half; dv <= half; ++dv) {
    const uchar* left_row = left.ptr<uchar>(vl + dv);
    const uchar* right_row = right.ptr<uchar>(vl + dv);
    for (int du = -half; du <= half; ++du) {
      const float x = 0.5f * (right_row[ur + du] + right_row[ur + du + 1]);
      sum += x;
      sum_squares += x * x;
      cross += (left_row[ul + du] - left_stats.mean) * x;
    }
  }
  const float n = static_cast<float>((2 * half + 1) * (2 * half + 1));
  const float variance_sum = sum_squares - sum * sum / n;
  if (!(variance_sum > 1e-3f)) return -1.0f;
  return cross * left_stats.inverse_norm / std::sqrt(variance_sum);
}

// Offset of the peak through three equally spaced scores from the middle one, in sample
// spacings; false when the middle one is not a strict maximum. `gaussian`: the vertex of the
// parabola through the scores' logarithms, i.e. of a Gaussian through the scores, where all
// three are positive (else the parabola's). A correlation peak of band-limited texture is
// closer to a Gaussian than to a parabola, and the parabola's misfit is what pulls its vertex
// toward whole pixels (results/subpixel_bias.md).
bool PeakOffset(float s_minus, float s_zero, float s_plus, bool gaussian, float* offset) {
  const float curvature = s_minus + s_plus - 2.0f * s_zero;
  if (!(curvature < 0.0f) || s_zero < s_minus || s_zero < s_plus) return false;
  *offset = 0.5f * (s_minus - s_plus) / curvature;
  if (gaussian && s_minus > 0.0f && s_plus > 0.0f) {
    const float log_minus = std::log(s_minus);
    const float log_plus = std::log(s_plus);
    const float log_curvature = log_minus + log_plus - 2.0f * std::log(s_zero);
    if (log_curvature < 0.0f) *offset = 0.5f * (log_minus - log_plus) / log_curvature;
  }
  return true;
}

// One pyramid level prepared for the direct alignment: both images smoothed alike (the
// spline's phase error lives in the shortest wavelengths, which the level resizes alias), the
// right one as spline coefficients.
struct DirectLevel {
  DirectLevel(const cv::Mat& left_level, const cv::Mat& right_level, double blur_px)
      : left(Smoothed(left_level, blur_px)), right_rows(Smoothed(right_level, blur_px)) {}
  static cv::Mat Smoothed(const cv::Mat& level, double blur_px) {
    cv::Mat image;
    level.convertTo(image, CV_32F);
    if (blur_px > 0.0) cv::GaussianBlur(image, image, cv::Size(0, 0), blur_px, blur_px);
    return image;
  }
  cv::Mat left;
  QuinticSplineRows right_rows;
};

// Direct sub-pixel alignment at one pyramid level: the right patch's centre x (level pixels,
// on the left patch's rows vl - half .. vl + half) that minimises sum (a R(x + du) + b - L)^2
// over the patch, with gain a and offset b free (what ZNCC is invariant to), by Gauss-Newton
// from `x_start`. R is sampled through `right_rows` (quintic spline: no interpolation bias
// worth a thousandth of a pixel, stereo/spline_rows.h). False when the patch leaves the
// spline's support, the normal equations are singular, or x moves more than a pixel.
bool AlignDirect(const cv::Mat& left_image, const QuinticSplineRows& right_rows, int ul, int vl,
                 int half, double x_start, double* x_out) {
  // left_image: CV_32FC1 (the level, smoothed as the right one was before its spline).
  constexpr int kMaxIterations = 10;
  constexpr double kConvergedPx = 1e-3;
  double x = x_start, gain = 1.0, offset = 0.0;
  const int width = 2 * half + 1;
  float values[31], slopes[31];  // one patch row; refine_half_window <= 15 (Check)
  CV_Assert(width <= 31);
  for (int iteration = 0; iteration < kMaxIterations; ++iteration) {
    if (!right_rows.Inside(x - half) || !right_rows.Inside(x + half)) return false;
    // Moments of the samples and residuals, from which the normal equations of (x, gain,
    // offset) follow: the Jacobian of a pixel's residual is (gain * slope, value, 1). Float
    // within a row (at most 31 terms), double across rows.
    double ss = 0, sv = 0, s1 = 0, vv = 0, v1 = 0, sr = 0, vr = 0, r1 = 0;
    const float a = static_cast<float>(gain), b = static_cast<float>(offset);
    for (int dv = -half; dv <= half; ++dv) {
      right_rows.SampleRun(vl + dv, x - half, width, values, slopes);
      const float* left_row = left_image.ptr<float>(vl + dv) + ul - half;
      float row_ss = 0, row_sv = 0, row_s = 0, row_vv = 0, row_v = 0, row_sr = 0, row_vr = 0,
            row_r = 0;
      for (int i = 0; i < width; ++i) {
        const float value = values[i], slope = slopes[i];
        const float residual = a * value + b - left_row[i];
        row_ss += slope * slope;
        row_sv += slope * value;
        row_s += slope;
        row_vv += value * value;
        row_v += value;
        row_sr += slope * residual;
        row_vr += value * residual;
        row_r += residual;
      }
      ss += row_ss, sv += row_sv, s1 += row_s, vv += row_vv, v1 += row_v;
      sr += row_sr, vr += row_vr, r1 += row_r;
    }
    const double n = static_cast<double>(width) * width;
    const double h[3][3] = {{gain * gain * ss, 0, 0}, {gain * sv, vv, 0}, {gain * s1, v1, n}};
    const double g[3] = {gain * sr, vr, r1};
    const cv::Matx33d normal(h[0][0], h[1][0], h[2][0], h[1][0], h[1][1], h[2][1], h[2][0], h[2][1],
                             h[2][2]);
    cv::Vec3d step;
    if (!cv::solve(normal, -cv::Vec3d(g[0], g[1], g[2]), step, cv::DECOMP_CHOLESKY)) return false;
    x += step[0];
    gain += step[1];
    offset += step[2];
    if (!(std::fabs(x - x_start) <= 1.0)) return false;
    if (std::fabs(step[0]) < kConvergedPx) break;
  }
  *x_out = x;
  return true;
}

// Refines a right-image u (level-0 pixels) by correlation at `level`. Returns false when the
// best score lies on the search border (no true maximum), is below the minimum correlation,
// or a patch leaves the image.
bool RefineByCorrelation(const FeatureSet& left, const FeatureSet& right, int level, float u_left,
                         float v_left, float u_right_guess, const StereoMatchOptions& options,
                         const DirectLevel* direct, float* u_right, float* score) {
  const cv::Mat& left_image = left.pyramid[level];
  const cv::Mat& right_image = right.pyramid[level];
  const int half = options.refine_half_window;
  const int search = options.refine_search_px;
  const cv::Point2d left_at_level = left.ImageToLevel(level, {u_left, v_left});
  const int ul = cvRound(left_at_level.x);
  const int vl = cvRound(left_at_level.y);
  // Keep the fractional part of the left position: the refined right u is relative to ul.
  const double left_offset = left_at_level.x - ul;
  const int ur0 = cvRound(right.ImageToLevel(level, {u_right_guess, v_left}).x - left_offset);
  if (vl - half < 0 || vl + half >= left_image.rows || ul - half < 0 ||
      ul + half >= left_image.cols || ur0 - search - half < 0 ||
      ur0 + search + half >= right_image.cols) {
    return false;
  }
  const PatchStats left_stats = ComputePatchStats(left_image, ul, vl, half);
  float scores[32];
  const int n = 2 * search + 1;
  int best = -1;
  float best_score = -2.0f;
  ZnccRange(left_image, right_image, ul, vl, ur0 - search, n, half, left_stats, scores);
  for (int i = 0; i < n; ++i) {
    if (scores[i] > best_score) {
      best_score = scores[i];
      best = i;
    }
  }
  if (best <= 0 || best >= n - 1 || best_score < options.min_correlation) return false;
  float delta = 0.0f;
  if (!PeakOffset(scores[best - 1], scores[best], scores[best + 1], options.gaussian_subpixel_fit,
                  &delta) ||
      delta < -1.0f || delta > 1.0f) {
    return false;
  }
  double right_u = ur0 - search + best + delta;
  if (direct != nullptr) {
    if (!AlignDirect(direct->left, direct->right_rows, ul, vl, half, right_u, &right_u)) {
      return false;
    }
  } else if (options.cancel_subpixel_bias) {
    // A parabola through correlation scores pulls the vertex toward whole pixels (pixel
    // locking: up to ±0.03 px on the benchmark flights, by the disparity's fractional part,
    // which biases depth where disparities cluster, as on a road seen from a fixed height). The
    // same fit on the right image shifted by half a pixel has the mirrored bias; the mean of
    // the two estimates cancels its first-order part (Shimizu & Okutomi, 2003). The half-shift
    // triple is centred on the half position nearest the first estimate.
    const int centre = delta >= 0.0f ? ur0 - search + best : ur0 - search + best - 1;
    if (centre - 1 - half >= 0 && centre + 2 + half < right_image.cols) {
      float half_offset = 0.0f;
      if (PeakOffset(ZnccHalfPixel(left_image, right_image, ul, vl, centre - 1, half, left_stats),
                     ZnccHalfPixel(left_image, right_image, ul, vl, centre, half, left_stats),
                     ZnccHalfPixel(left_image, right_image, ul, vl, centre + 1, half, left_stats),
                     options.gaussian_subpixel_fit, &half_offset)) {
        right_u = 0.5 * (right_u + (centre + 0.5 + half_offset));
      }
    }
  }
  *u_right = static_cast<float>(right.LevelToImage(level, {right_u + left_offset, 0.0}).x);
  *score = best_score;
  return true;
}

}  // namespace

void StereoMatchOptions::Check() const {
  if (max_descriptor_distance < 0 || max_descriptor_distance > 256) {
    throw std::invalid_argument("field 'max_descriptor_distance': expected 0..256");
  }
  RequirePositive("row_tolerance_px", row_tolerance_px);
  RequirePositive("min_depth_m", min_depth_m);
  RequirePositive("max_depth_m", max_depth_m);
  if (max_depth_m <= min_depth_m) {
    throw std::invalid_argument("field 'max_depth_m': expected > min_depth_m");
  }
  RequirePositive("prior_window_px", prior_window_px);
  if (refine_half_window < 1 || refine_half_window > 15) {
    throw std::invalid_argument("field 'refine_half_window': expected 1..15");
  }
  if (refine_search_px < 1 || refine_search_px > 15) {
    throw std::invalid_argument("field 'refine_search_px': expected 1..15");
  }
  if (!(direct_alignment_blur_px >= 0.0 && direct_alignment_blur_px <= 5.0)) {
    throw std::invalid_argument("field 'direct_alignment_blur_px': expected 0..5");
  }
  if (!(min_correlation > -1.0 && min_correlation < 1.0)) {
    throw std::invalid_argument("field 'min_correlation': expected in (-1, 1)");
  }
}

nlohmann::ordered_json StereoMatchOptionsToJson(const StereoMatchOptions& options) {
  nlohmann::ordered_json j;
  j["max_descriptor_distance"] = options.max_descriptor_distance;
  j["row_tolerance_px"] = options.row_tolerance_px;
  j["min_depth_m"] = options.min_depth_m;
  j["max_depth_m"] = options.max_depth_m;
  j["prior_window_px"] = options.prior_window_px;
  j["use_prior_without_match"] = options.use_prior_without_match;
  j["refine_half_window"] = options.refine_half_window;
  j["refine_search_px"] = options.refine_search_px;
  j["min_correlation"] = options.min_correlation;
  j["cancel_subpixel_bias"] = options.cancel_subpixel_bias;
  j["gaussian_subpixel_fit"] = options.gaussian_subpixel_fit;
  j["direct_subpixel_alignment"] = options.direct_subpixel_alignment;
  j["direct_alignment_blur_px"] = options.direct_alignment_blur_px;
  return j;
}

void StereoMatchOptionsFromJson(const nlohmann::json& json, const std::string& context,
                                StereoMatchOptions* options) {
  JsonObjectReader reader(json, context);
  reader.Read("max_descriptor_distance", &options->max_descriptor_distance);
  reader.Read("row_tolerance_px", &options->row_tolerance_px);
  reader.Read("min_depth_m", &options->min_depth_m);
  reader.Read("max_depth_m", &options->max_depth_m);
  reader.Read("prior_window_px", &options->prior_window_px);
  reader.Read("use_prior_without_match", &options->use_prior_without_match);
  reader.Read("refine_half_window", &options->refine_half_window);
  reader.Read("refine_search_px", &options->refine_search_px);
  reader.Read("min_correlation", &options->min_correlation);
  reader.Read("cancel_subpixel_bias", &options->cancel_subpixel_bias);
  reader.Read("gaussian_subpixel_fit", &options->gaussian_subpixel_fit);
  reader.Read("direct_subpixel_alignment", &options->direct_subpixel_alignment);
  reader.Read("direct_alignment_blur_px", &options->direct_alignment_blur_px);
  reader.Finish();
}

StereoMatchStats MatchStereo(const FeatureSet& left, const FeatureSet& right,
                             const cv::Mat& disparity_prior, const StereoRig& rig,
                             const StereoMatchOptions& options, std::vector<float>* u_right) {
  StereoMatchStats stats;
  const int num_left = left.size();
  u_right->assign(num_left, -1.0f);
  if (num_left == 0 || left.pyramid.empty()) return stats;
  const bool has_prior = !disparity_prior.empty();
  if (has_prior) {
    CV_Assert(disparity_prior.type() == CV_32FC1 && disparity_prior.rows == left.pyramid[0].rows &&
              disparity_prior.cols == left.pyramid[0].cols);
  }

  // Right features indexed by every image row their tolerance band covers. The row lists are
  // kept per thread from call to call (refilled, not reallocated: fewer allocations on the
  // prefetch threads, which match at once; results/vo_speed.md).
  const int rows = left.pyramid[0].rows;
  thread_local std::vector<std::vector<int>> right_by_row;
  if (static_cast<int>(right_by_row.size()) < rows) right_by_row.resize(rows);
  for (int row = 0; row < rows; ++row) right_by_row[row].clear();
  for (int j = 0; j < right.size(); ++j) {
    const cv::KeyPoint& keypoint = right.keypoints[j];
    const double tolerance = options.row_tolerance_px * right.level_scale[keypoint.octave];
    const int low = std::max(0, static_cast<int>(std::floor(keypoint.pt.y - tolerance)));
    const int high = std::min(rows - 1, static_cast<int>(std::ceil(keypoint.pt.y + tolerance)));
    for (int row = low; row <= high; ++row) right_by_row[row].push_back(j);
  }

  // The levels prepared for the direct alignment, on first use.
  std::vector<std::unique_ptr<DirectLevel>> direct_levels(right.pyramid.size());
  const auto direct_level = [&](int level) -> const DirectLevel* {
    if (!options.direct_subpixel_alignment) return nullptr;
    if (!direct_levels[level]) {
      direct_levels[level] = std::make_unique<DirectLevel>(
          left.pyramid[level], right.pyramid[level], options.direct_alignment_blur_px);
    }
    return direct_levels[level].get();
  };

  const double focal_baseline = rig.fx * rig.baseline_m;
  const double min_disparity = focal_baseline / options.max_depth_m;
  const double max_disparity = focal_baseline / options.min_depth_m;
  for (int i = 0; i < num_left; ++i) {
    const cv::KeyPoint& keypoint = left.keypoints[i];
    const float u = keypoint.pt.x;
    const float v = keypoint.pt.y;
    const int row = std::min(rows - 1, std::max(0, cvRound(v)));
    double low_u = u - max_disparity;
    double high_u = u - min_disparity;
    float prior = -1.0f;
    if (has_prior) {
      const int col = std::min(disparity_prior.cols - 1, std::max(0, cvRound(u)));
      prior = disparity_prior.at<float>(row, col);
      if (prior > 0.0f) {
        low_u = std::max(low_u, u - prior - options.prior_window_px);
        high_u = std::min(high_u, u - prior + options.prior_window_px);
      }
    }
    int best_distance = options.max_descriptor_distance + 1;
    int best_index = -1;
    const unsigned char* descriptor = left.descriptors.ptr<unsigned char>(i);
    for (int j : right_by_row[row]) {
      const cv::KeyPoint& candidate = right.keypoints[j];
      if (std::abs(candidate.octave - keypoint.octave) > 1) continue;
      if (candidate.pt.x < low_u || candidate.pt.x > high_u) continue;
      const int distance = DescriptorDistance(descriptor, right.descriptors.ptr<unsigned char>(j));
      if (distance < best_distance) {
        best_distance = distance;
        best_index = j;
      }
    }
    float guess = -1.0f;
    bool from_prior = false;
    if (best_index >= 0) {
      guess = right.keypoints[best_index].pt.x;
    } else if (prior > 0.0f && options.use_prior_without_match && !right.pyramid.empty()) {
      guess = u - prior;
      from_prior = true;
    } else {
      continue;
    }
    float refined = -1.0f;
    float cost = 0.0f;
    if (!RefineByCorrelation(left, right, keypoint.octave, u, v, guess, options,
                             direct_level(keypoint.octave), &refined, &cost)) {
      ++stats.rejected_by_refinement;
      continue;
    }
    const double disparity = u - refined;
    if (disparity < min_disparity || disparity > max_disparity) {
      ++stats.rejected_by_refinement;
      continue;
    }
    if (prior > 0.0f && std::fabs(disparity - prior) > options.prior_window_px + 1.0) {
      ++stats.rejected_by_refinement;
      continue;
    }
    (*u_right)[i] = refined;
    ++stats.accepted;
    if (from_prior) {
      ++stats.prior_matches;
    } else {
      ++stats.descriptor_matches;
    }
  }

  return stats;
}

}  // namespace pavemap
