#include "stereo/motion_stereo.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <nlohmann/json.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <opencv2/core/eigen.hpp>
#include <opencv2/imgproc.hpp>
#include <stdexcept>
#include <vector>

#include "core/error.h"
#include "core/json_fields.h"
#include "stereo/stereo_matcher.h"

namespace pavemap {
namespace {

[[noreturn]] void Invalid(const char* field, const std::string& expected) {
  throw std::invalid_argument(std::string("motion_stereo.") + field + ": expected " + expected);
}

void RequireRange(const char* field, double value, double low, double high) {
  if (!(value >= low && value <= high)) {
    Invalid(field, "a value in [" + std::to_string(low) + ", " + std::to_string(high) +
                       "], got " + std::to_string(value));
  }
}

MotionStereoDepth Failed(const std::string& why) {
  MotionStereoDepth result;
  result.failure = why;
  return result;
}

}  // namespace

const char* ToString(DepthConflictPolicy policy) {
  switch (policy) {
    case DepthConflictPolicy::kDrop:
      return "drop";
    case DepthConflictPolicy::kRig:
      return "rig";
    case DepthConflictPolicy::kMotion:
      return "motion";
  }
  return "?";
}

DepthConflictPolicy ParseDepthConflictPolicy(const std::string& name, const std::string& context) {
  for (DepthConflictPolicy p :
       {DepthConflictPolicy::kDrop, DepthConflictPolicy::kRig, DepthConflictPolicy::kMotion}) {
    if (name == ToString(p)) return p;
  }
  throw InputError(context + ": unknown depth conflict policy '" + name +
                   "', expected one of drop, rig, motion");
}

void MotionStereoOptions::Check() const {
  RequireRange("min_baseline_ratio", min_baseline_ratio, 1e-3, 1.0);
  RequireRange("max_baseline_ratio", max_baseline_ratio, min_baseline_ratio, 1.0);
  RequireRange("target_baseline_ratio", target_baseline_ratio, min_baseline_ratio,
               max_baseline_ratio);
  RequireRange("max_partner_offset", max_partner_offset, 1, 1000);
  RequireRange("max_axial_fraction", max_axial_fraction, 0.0, 1.0);
  RequireRange("min_rig_sigma_m", min_rig_sigma_m, 0.0, 1e3);
  RequireRange("depth_quantile", depth_quantile, 0.0, 0.25);
  RequireRange("depth_margin", depth_margin, 0.0, 0.9);
  if (downsample != 1 && downsample != 2) Invalid("downsample", "1 or 2, got " + std::to_string(downsample));
  RequireRange("disparity_sigma_px", disparity_sigma_px, 1e-3, 10.0);
  RequireRange("agreement_sigmas", agreement_sigmas, 0.1, 100.0);
  RequireRange("min_confidence", min_confidence, 0.0, 1.0);
}

nlohmann::ordered_json MotionStereoOptionsToJson(const MotionStereoOptions& o) {
  nlohmann::ordered_json j;
  j["enabled"] = o.enabled;
  j["target_baseline_ratio"] = o.target_baseline_ratio;
  j["min_baseline_ratio"] = o.min_baseline_ratio;
  j["max_baseline_ratio"] = o.max_baseline_ratio;
  j["max_partner_offset"] = o.max_partner_offset;
  j["max_axial_fraction"] = o.max_axial_fraction;
  j["min_rig_sigma_m"] = o.min_rig_sigma_m;
  j["depth_quantile"] = o.depth_quantile;
  j["depth_margin"] = o.depth_margin;
  j["downsample"] = o.downsample;
  j["disparity_sigma_px"] = o.disparity_sigma_px;
  j["min_confidence"] = o.min_confidence;
  j["agreement_sigmas"] = o.agreement_sigmas;
  j["conflict"] = ToString(o.conflict);
  j["keep_rig_only"] = o.keep_rig_only;
  return j;
}

void MotionStereoOptionsFromJson(const nlohmann::json& json, const std::string& context,
                                 MotionStereoOptions* o) {
  JsonObjectReader reader(json, context);
  reader.Read("enabled", &o->enabled);
  reader.Read("target_baseline_ratio", &o->target_baseline_ratio);
  reader.Read("min_baseline_ratio", &o->min_baseline_ratio);
  reader.Read("max_baseline_ratio", &o->max_baseline_ratio);
  reader.Read("max_partner_offset", &o->max_partner_offset);
  reader.Read("max_axial_fraction", &o->max_axial_fraction);
  reader.Read("min_rig_sigma_m", &o->min_rig_sigma_m);
  reader.Read("depth_quantile", &o->depth_quantile);
  reader.Read("depth_margin", &o->depth_margin);
  reader.Read("downsample", &o->downsample);
  reader.Read("disparity_sigma_px", &o->disparity_sigma_px);
  reader.Read("min_confidence", &o->min_confidence);
  reader.Read("agreement_sigmas", &o->agreement_sigmas);
  std::string text;
  if (reader.Read("conflict", &text)) o->conflict = ParseDepthConflictPolicy(text, reader.context());
  reader.Read("keep_rig_only", &o->keep_rig_only);
  reader.Finish();
}

int ChooseMotionStereoPartner(const std::vector<Rigid3d>& world_from_cams, int k, double depth_m,
                              const MotionStereoOptions& options) {
  const int n = static_cast<int>(world_from_cams.size());
  if (k < 0 || k >= n || !(depth_m > 0.0)) return -1;
  const Rigid3d cam_from_world = world_from_cams[k].Inverse();
  const double target = options.target_baseline_ratio * depth_m;
  const double low = options.min_baseline_ratio * depth_m;
  const double high = options.max_baseline_ratio * depth_m;
  // Later keyframes first: keyframe k pairs with k + m and k + m with k + 2m, so no pair is
  // matched twice (twice the same pair would fuse as two views with one shared error).
  for (int direction : {+1, -1}) {
    int best = -1;
    double best_error = std::numeric_limits<double>::infinity();
    for (int m = 1; m <= options.max_partner_offset; ++m) {
      const int j = k + direction * m;
      if (j < 0 || j >= n) break;
      // The partner's centre in the keyframe's camera frame.
      const Eigen::Vector3d t = cam_from_world * world_from_cams[j].translation;
      const double b = t.norm();
      if (b > high) break;  // the flight only moves away from here on
      if (b < low || std::abs(t.z()) > options.max_axial_fraction * b) continue;
      if (std::abs(b - target) < best_error) {
        best_error = std::abs(b - target);
        best = j;
      }
    }
    if (best >= 0) return best;
  }
  return -1;
}

bool DepthQuantiles(const cv::Mat& depth, double q, double* low, double* median, double* high) {
  if (depth.empty() || depth.type() != CV_32FC1) return false;
  // The mean over 17 x 17 pixels: the rig's depth noise (tens of cm per pixel at 5-7 m)
  // would otherwise widen the quantiles, and with them the search range, far beyond the
  // scene's own depth range (tilt, kerbs).
  cv::Mat valid = (depth > 0.f) & (depth < std::numeric_limits<float>::max());
  cv::Mat valid_f, depth_valid;
  valid.convertTo(valid_f, CV_32F, 1.0 / 255.0);
  depth.copyTo(depth_valid);
  depth_valid.setTo(0.f, ~valid);
  cv::Mat sum_depth, sum_valid;
  const cv::Size window(17, 17);
  cv::boxFilter(depth_valid, sum_depth, CV_32F, window, cv::Point(-1, -1), false);
  cv::boxFilter(valid_f, sum_valid, CV_32F, window, cv::Point(-1, -1), false);
  std::vector<float> values;
  values.reserve(static_cast<size_t>(depth.rows / 4 + 1) * (depth.cols / 4 + 1));
  for (int v = 0; v < depth.rows; v += 4) {
    const float* d_row = sum_depth.ptr<float>(v);
    const float* n_row = sum_valid.ptr<float>(v);
    for (int u = 0; u < depth.cols; u += 4) {
      if (n_row[u] >= 0.5f * window.area()) values.push_back(d_row[u] / n_row[u]);
    }
  }
  if (values.size() < 100) return false;
  const auto at = [&values](double fraction) {
    const size_t i = std::min(values.size() - 1, static_cast<size_t>(fraction * values.size()));
    std::nth_element(values.begin(), values.begin() + static_cast<long>(i), values.end());
    return static_cast<double>(values[i]);
  };
  *low = at(q);
  *high = at(1.0 - q);
  *median = at(0.5);
  return true;
}

MotionStereoDepth ComputeMotionStereo(const cv::Mat& image, const cv::Mat& partner_image,
                                      const Rigid3d& partner_from_cam, const StereoRig& rig,
                                      double min_depth_m, double max_depth_m,
                                      const MotionStereoOptions& options,
                                      const StereoOptions& matcher_options) {
  const cv::Size size(rig.width, rig.height);
  if (image.empty() || partner_image.empty()) return Failed("empty image");
  if (image.size() != size || partner_image.size() != size || image.type() != CV_8UC1 ||
      partner_image.type() != CV_8UC1) {
    return Failed("images must be 8-bit gray of the rig's size");
  }
  if (!(min_depth_m > 0.0) || !(max_depth_m > min_depth_m)) return Failed("bad depth range");
  const double baseline = partner_from_cam.translation.norm();
  if (!(baseline > 1e-6)) return Failed("zero baseline");

  // OpenCV's convention: X2 = R X1 + T with camera 1 = this keyframe.
  cv::Mat camera = (cv::Mat_<double>(3, 3) << rig.fx, 0, rig.cx, 0, rig.fy, rig.cy, 0, 0, 1);
  cv::Mat no_distortion = cv::Mat::zeros(1, 5, CV_64F);
  cv::Mat rotation, translation;
  cv::eigen2cv(Eigen::Matrix3d(partner_from_cam.rotation.toRotationMatrix()), rotation);
  cv::eigen2cv(Eigen::Vector3d(partner_from_cam.translation), translation);
  cv::Mat r1, r2, p1, p2, q;
  try {
    cv::stereoRectify(camera, no_distortion, camera, no_distortion, size, rotation, translation,
                      r1, r2, p1, p2, q, cv::CALIB_ZERO_DISPARITY, -1.0, size);
  } catch (const cv::Exception& error) {
    return Failed(std::string("stereoRectify failed: ") + error.what());
  }
  const bool vertical = std::abs(p2.at<double>(1, 3)) > std::abs(p2.at<double>(0, 3));
  const int axis = vertical ? 1 : 0;
  // The partner's pixel is at x1 + f T'/Z along the axis; SGBM wants x2 = x1 - d, d > 0, so
  // when T' > 0 both images are mirrored along the axis first.
  const bool mirror = p2.at<double>(axis, 3) > 0.0;
  const int mirror_code = vertical ? 0 : 1;

  // stereoRectify's rotations R1, R2, but a rectified camera of our own: the rig's focal
  // length (no loss of resolution) and an image just large enough to hold every pixel of the
  // keyframe. stereoRectify's own P1/P2 must fit one image size to both views, which with a
  // few degrees of yaw between keyframes zooms in by up to 30 % (alpha = 0) or out (alpha =
  // 1). The pair's common principal point keeps CALIB_ZERO_DISPARITY's disparity = f B / Z.
  const cv::Mat r1_camera_inverse = r1 * camera.inv();
  double x_min = std::numeric_limits<double>::infinity(), x_max = -x_min;
  double y_min = x_min, y_max = x_max;
  for (const cv::Point2d& corner : {cv::Point2d(0, 0), cv::Point2d(rig.width - 1, 0),
                                    cv::Point2d(0, rig.height - 1),
                                    cv::Point2d(rig.width - 1, rig.height - 1)}) {
    const cv::Mat ray = r1_camera_inverse * (cv::Mat_<double>(3, 1) << corner.x, corner.y, 1.0);
    const double z = ray.at<double>(2);
    if (!(z > 0.1)) return Failed("rectification turns the image away from the scene");
    const double x = rig.fx * ray.at<double>(0) / z, y = rig.fy * ray.at<double>(1) / z;
    x_min = std::min(x_min, x);
    x_max = std::max(x_max, x);
    y_min = std::min(y_min, y);
    y_max = std::max(y_max, y);
  }
  const cv::Size rect_size(static_cast<int>(std::ceil(x_max - x_min)) + 1,
                           static_cast<int>(std::ceil(y_max - y_min)) + 1);
  if (rect_size.width > 2 * rig.width || rect_size.height > 2 * rig.height) {
    return Failed("rectified image too large (views too different)");
  }
  const double focal = vertical ? rig.fy : rig.fx;
  // One focal length for both axes (the rig's fx = fy within calibration noise).
  cv::Mat rect_camera = (cv::Mat_<double>(3, 3) << focal, 0, -x_min * focal / rig.fx, 0, focal,
                         -y_min * focal / rig.fy, 0, 0, 1);
  cv::Mat map_x, map_y, rect1, rect2;
  cv::initUndistortRectifyMap(camera, no_distortion, r1, rect_camera, rect_size, CV_32FC1, map_x,
                              map_y);
  cv::remap(image, rect1, map_x, map_y, cv::INTER_LINEAR, cv::BORDER_CONSTANT, 0);
  // Where the rectified keyframe has image content: a matching block that reaches into the
  // black border beside it is biased (measured: too-deep blobs at the map's rim).
  cv::Mat image_valid;
  cv::remap(cv::Mat(size, CV_8UC1, cv::Scalar(255)), image_valid, map_x, map_y,
            cv::INTER_NEAREST, cv::BORDER_CONSTANT, 0);
  cv::initUndistortRectifyMap(camera, no_distortion, r2, rect_camera, rect_size, CV_32FC1, map_x,
                              map_y);
  cv::remap(partner_image, rect2, map_x, map_y, cv::INTER_LINEAR, cv::BORDER_CONSTANT, 0);
  // Where the rectified partner has image content (matches outside it are invented by SGBM
  // from the black border).
  cv::Mat partner_valid;
  cv::remap(cv::Mat(size, CV_8UC1, cv::Scalar(255)), partner_valid, map_x, map_y,
            cv::INTER_NEAREST, cv::BORDER_CONSTANT, 0);

  // The rectified camera of the matched images (downsampled: pixel centres stay centres).
  const int factor = options.downsample;
  if (factor > 1) {
    cv::resize(rect1, rect1, cv::Size(), 1.0 / factor, 1.0 / factor, cv::INTER_AREA);
    cv::resize(rect2, rect2, cv::Size(), 1.0 / factor, 1.0 / factor, cv::INTER_AREA);
    cv::resize(partner_valid, partner_valid, rect2.size(), 0, 0, cv::INTER_NEAREST);
    cv::resize(image_valid, image_valid, rect1.size(), 0, 0, cv::INTER_NEAREST);
    const cv::Mat scale = (cv::Mat_<double>(3, 3) << 1.0 / factor, 0, 0.5 / factor - 0.5, 0,
                           1.0 / factor, 0.5 / factor - 0.5, 0, 0, 1);
    rect_camera = scale * rect_camera;
  }
  const double matched_focal = rect_camera.at<double>(axis, axis);
  const double focal_baseline = matched_focal * baseline;

  // Oriented so that the epipolar lines are rows and the partner is the "right" image.
  const auto orient = [&](const cv::Mat& in) {
    cv::Mat out = in;
    if (mirror) cv::flip(out, out, mirror_code);
    if (vertical) {
      cv::Mat t;
      cv::transpose(out, t);
      out = t;
    }
    return out;
  };
  const auto unorient = [&](const cv::Mat& in) {
    cv::Mat out = in;
    if (vertical) {
      cv::Mat t;
      cv::transpose(out, t);
      out = t;
    }
    if (mirror) cv::flip(out, out, mirror_code);
    return out;
  };
  const cv::Mat left = orient(rect1);
  cv::Mat right = orient(rect2);
  partner_valid = orient(partner_valid);
  image_valid = orient(image_valid);

  StereoRig matched_rig;
  matched_rig.width = left.cols;
  matched_rig.height = left.rows;
  matched_rig.fx = matched_focal;
  matched_rig.fy = matched_focal;
  matched_rig.cx = 0.5 * (left.cols - 1);
  matched_rig.cy = 0.5 * (left.rows - 1);
  matched_rig.baseline_m = baseline;
  StereoOptions matcher = matcher_options;
  // One pixel of margin at both ends for the sub-pixel step.
  const int d_low = std::max(0, static_cast<int>(std::floor(focal_baseline / max_depth_m)) - 1);
  const int d_high = static_cast<int>(std::ceil(focal_baseline / min_depth_m)) + 1;
  matcher.min_disparity = 0;
  matcher.num_disparities = std::max(16, (d_high - d_low + 15) / 16 * 16);
  if (d_low + matcher.num_disparities >= matched_rig.width / 2) {
    return Failed("baseline too long for the image: disparity up to " +
                  std::to_string(d_low + matcher.num_disparities) + " px of " +
                  std::to_string(matched_rig.width));
  }
  // SGBM leaves the first min_disparity + num_disparities columns invalid. Shifting the
  // partner by d_low columns instead of searching from d_low gives back d_low of them (the
  // keyframe pixels that the partner does see).
  if (d_low > 0) {
    cv::Mat shifted = cv::Mat::zeros(right.size(), right.type());
    right(cv::Rect(0, 0, right.cols - d_low, right.rows))
        .copyTo(shifted(cv::Rect(d_low, 0, right.cols - d_low, right.rows)));
    right = shifted;
  }
  FrameStereo stereo;
  try {
    const StereoMatcher stereo_matcher(matched_rig, matcher);
    StereoOutputs outputs;
    outputs.plane = false;
    stereo = stereo_matcher.Compute(left, right, outputs);
  } catch (const std::exception& error) {
    return Failed(std::string("matching failed: ") + error.what());
  }
  if (!stereo.ok) return Failed(stereo.failure);
  // A match must land inside the partner's content, a matching block away from its border.
  const int border = matcher.block_size / 2 + 2;
  const cv::Mat block =
      cv::getStructuringElement(cv::MORPH_RECT, cv::Size(2 * border + 1, 2 * border + 1));
  cv::erode(partner_valid, partner_valid, block, cv::Point(-1, -1), 1, cv::BORDER_CONSTANT,
            cv::Scalar(0));
  cv::erode(image_valid, image_valid, block, cv::Point(-1, -1), 1, cv::BORDER_CONSTANT,
            cv::Scalar(0));
  const float min_confidence = static_cast<float>(options.min_confidence);
  for (int y = 0; y < stereo.disparity.rows; ++y) {
    float* d_row = stereo.disparity.ptr<float>(y);
    float* c_row = stereo.confidence.ptr<float>(y);
    const uint8_t* p_row = partner_valid.ptr<uint8_t>(y);
    const uint8_t* i_row = image_valid.ptr<uint8_t>(y);
    for (int x = 0; x < stereo.disparity.cols; ++x) {
      if (!(d_row[x] > 0.f)) continue;
      const int xr = static_cast<int>(std::lround(x - d_row[x] - d_low));
      if (xr < 0 || xr >= partner_valid.cols || p_row[xr] == 0 || i_row[x] == 0 ||
          c_row[x] < min_confidence) {
        d_row[x] = -1.f;
        c_row[x] = 0.f;
      }
    }
  }

  // Back on the rectified grid of camera 1, then sampled at each keyframe pixel's rectified
  // position H (u, v, 1) with H = K_rect R1 K^-1. Validity is warped beside the disparity so
  // that no interpolated value mixes in an invalid neighbour. Disparity, validity and
  // confidence travel as the channels of one image: one transpose/flip and one warp, with
  // per channel the arithmetic of a 1-channel warp.
  cv::Mat valid;
  cv::compare(stereo.disparity, 0.f, valid, cv::CMP_GT);
  valid.convertTo(valid, CV_32F, 1.0 / 255.0);
  cv::Mat channels;
  cv::merge(std::vector<cv::Mat>{stereo.disparity + static_cast<float>(d_low), valid,
                                 stereo.confidence},
            channels);
  channels = unorient(channels);
  const cv::Mat homography = rect_camera * r1_camera_inverse;
  cv::Mat channels_cam;
  const int flags = cv::INTER_LINEAR | cv::WARP_INVERSE_MAP;
  cv::warpPerspective(channels, channels_cam, homography, size, flags, cv::BORDER_CONSTANT, 0);

  MotionStereoDepth result;
  result.ok = true;
  result.baseline_m = baseline;
  result.vertical = vertical;
  result.min_disparity = d_low;
  result.num_disparities = matcher.num_disparities;
  result.depth_m = cv::Mat::zeros(size, CV_32F);
  result.depth_sigma_m = cv::Mat::zeros(size, CV_32F);
  result.confidence = cv::Mat::zeros(size, CV_32F);
  // Z_rect = f B / d; the keyframe's z = Z_rect / (R1 K^-1 (u, v, 1))_z (a ray's rectified z
  // component is linear in u, v).
  const double a = r1_camera_inverse.at<double>(2, 0);
  const double b = r1_camera_inverse.at<double>(2, 1);
  const double c = r1_camera_inverse.at<double>(2, 2);
  const double sigma_scale = options.disparity_sigma_px / focal_baseline;
  long num_valid = 0;
  for (int v = 0; v < size.height; ++v) {
    const cv::Vec3f* in = channels_cam.ptr<cv::Vec3f>(v);  // disparity, valid, confidence
    float* z_row = result.depth_m.ptr<float>(v);
    float* s_row = result.depth_sigma_m.ptr<float>(v);
    float* conf_row = result.confidence.ptr<float>(v);
    for (int u = 0; u < size.width; ++u) {
      const float d = in[u][0];
      if (!(in[u][1] > 0.999f) || !(d > 0.f)) continue;
      const double ray_z = a * u + b * v + c;
      if (!(ray_z > 1e-3)) continue;
      const double z = focal_baseline / d / ray_z;
      if (!(z >= min_depth_m * 0.5 && z <= max_depth_m * 2.0)) continue;
      z_row[u] = static_cast<float>(z);
      s_row[u] = static_cast<float>(sigma_scale * z * z);
      conf_row[u] = std::clamp(in[u][2], 0.f, 1.f);
      ++num_valid;
    }
  }
  result.valid_ratio = static_cast<double>(num_valid) / (static_cast<double>(size.area()));
  return result;
}

CombinedDepth CombineRigAndMotionDepth(const cv::Mat& rig_depth, const cv::Mat& rig_confidence,
                                       double rig_sigma_scale, const MotionStereoDepth& motion,
                                       const MotionStereoOptions& options) {
  if (rig_depth.type() != CV_32FC1 || motion.depth_m.size() != rig_depth.size() ||
      (!rig_confidence.empty() &&
       (rig_confidence.type() != CV_32FC1 || rig_confidence.size() != rig_depth.size()))) {
    throw std::invalid_argument(
        "CombineRigAndMotionDepth: rig depth/confidence and motion depth must be CV_32F of one size");
  }
  CombinedDepth out;
  out.depth_m = cv::Mat::zeros(rig_depth.size(), CV_32F);
  out.depth_sigma_m = cv::Mat::zeros(rig_depth.size(), CV_32F);
  out.confidence = cv::Mat::zeros(rig_depth.size(), CV_32F);
  const double k2 = options.agreement_sigmas * options.agreement_sigmas;
  for (int v = 0; v < rig_depth.rows; ++v) {
    const float* zr_row = rig_depth.ptr<float>(v);
    const float* cr_row = rig_confidence.empty() ? nullptr : rig_confidence.ptr<float>(v);
    const float* zm_row = motion.depth_m.ptr<float>(v);
    const float* sm_row = motion.depth_sigma_m.ptr<float>(v);
    const float* cm_row = motion.confidence.ptr<float>(v);
    float* z_row = out.depth_m.ptr<float>(v);
    float* s_row = out.depth_sigma_m.ptr<float>(v);
    float* c_row = out.confidence.ptr<float>(v);
    for (int u = 0; u < rig_depth.cols; ++u) {
      const double zr = zr_row[u];
      const double cr = cr_row == nullptr ? 1.0 : cr_row[u];
      const bool has_rig = std::isfinite(zr) && zr > 0.0 && cr > 0.0;
      const double zm = zm_row[u];
      const bool has_motion = zm > 0.0;
      const double sr = rig_sigma_scale * zr * zr;
      if (has_rig && has_motion) {
        const double sm = sm_row[u];
        const double diff = zr - zm;
        if (diff * diff <= k2 * (sr * sr + sm * sm)) {
          // Independent errors (different image pairs): the inverse-variance mean.
          const double wr = 1.0 / (sr * sr), wm = 1.0 / (sm * sm);
          z_row[u] = static_cast<float>((wr * zr + wm * zm) / (wr + wm));
          s_row[u] = static_cast<float>(1.0 / std::sqrt(wr + wm));
          c_row[u] = static_cast<float>(std::max(cr, static_cast<double>(cm_row[u])));
          ++out.stats.agree;
          continue;
        }
        ++out.stats.conflict;
        if (options.conflict == DepthConflictPolicy::kRig) {
          z_row[u] = static_cast<float>(zr);
          s_row[u] = static_cast<float>(sr);
          c_row[u] = static_cast<float>(cr);
        } else if (options.conflict == DepthConflictPolicy::kMotion) {
          z_row[u] = static_cast<float>(zm);
          s_row[u] = sm_row[u];
          c_row[u] = cm_row[u];
        }
      } else if (has_motion) {
        z_row[u] = static_cast<float>(zm);
        s_row[u] = sm_row[u];
        c_row[u] = cm_row[u];
        ++out.stats.motion_only;
      } else if (has_rig) {
        ++out.stats.rig_only;
        if (options.keep_rig_only) {
          z_row[u] = static_cast<float>(zr);
          s_row[u] = static_cast<float>(sr);
          c_row[u] = static_cast<float>(cr);
        }
      }
    }
  }
  return out;
}

}  // namespace pavemap
