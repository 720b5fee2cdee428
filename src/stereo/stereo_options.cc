#include "stereo/stereo_options.h"

#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>
#include <stdexcept>

#include "core/error.h"
#include "core/json_fields.h"

namespace pavemap {
namespace {

[[noreturn]] void Invalid(const char* field, const std::string& expected) {
  throw std::invalid_argument(std::string("stereo.") + field + ": expected " + expected);
}

void RequireRange(const char* field, double value, double low, double high) {
  if (!(value >= low && value <= high)) {
    Invalid(field, "a value in [" + std::to_string(low) + ", " + std::to_string(high) +
                       "], got " + std::to_string(value));
  }
}

}  // namespace

const char* ToString(SgbmMode mode) {
  switch (mode) {
    case SgbmMode::kSgbm:
      return "sgbm";
    case SgbmMode::kHh:
      return "hh";
    case SgbmMode::kSgbm3Way:
      return "sgbm_3way";
    case SgbmMode::kHh4:
      return "hh4";
  }
  return "?";
}

SgbmMode ParseSgbmMode(const std::string& name, const std::string& context) {
  for (SgbmMode mode : {SgbmMode::kSgbm, SgbmMode::kHh, SgbmMode::kSgbm3Way, SgbmMode::kHh4}) {
    if (name == ToString(mode)) return mode;
  }
  throw InputError(context + ": unknown SGBM mode '" + name +
                   "', expected one of sgbm, hh, sgbm_3way, hh4");
}

const char* ToString(PlaneFitSpace space) {
  switch (space) {
    case PlaneFitSpace::kDisparity:
      return "disparity";
    case PlaneFitSpace::kMetric:
      return "metric";
  }
  return "?";
}

PlaneFitSpace ParsePlaneFitSpace(const std::string& name, const std::string& context) {
  if (name == "disparity") return PlaneFitSpace::kDisparity;
  if (name == "metric") return PlaneFitSpace::kMetric;
  throw InputError(context + ": unknown plane fit space '" + name +
                   "', expected disparity or metric");
}

const char* ToString(PlaneSeed seed) {
  switch (seed) {
    case PlaneSeed::kSparse:
      return "sparse";
    case PlaneSeed::kSgbm:
      return "sgbm";
  }
  return "?";
}

PlaneSeed ParsePlaneSeed(const std::string& name, const std::string& context) {
  if (name == "sparse") return PlaneSeed::kSparse;
  if (name == "sgbm") return PlaneSeed::kSgbm;
  throw InputError(context + ": unknown plane seed '" + name + "', expected sparse or sgbm");
}

void StereoOptions::Check() const {
  if (!(min_depth_m > 0.0) || !(max_depth_m > min_depth_m)) {
    Invalid("min_depth_m/max_depth_m", "0 < min_depth_m < max_depth_m");
  }
  if (num_disparities < 0 || num_disparities % 16 != 0) {
    Invalid("num_disparities", "0 (automatic) or a positive multiple of 16, got " +
                                   std::to_string(num_disparities));
  }
  if (block_size < 1 || block_size > 11 || block_size % 2 == 0) {
    Invalid("block_size", "an odd number in [1, 11], got " + std::to_string(block_size));
  }
  if (p1_factor < 0 || p2_factor <= p1_factor) Invalid("p1_factor/p2_factor", "0 <= p1 < p2");
  RequireRange("pre_filter_cap", pre_filter_cap, 1, 63);
  RequireRange("uniqueness_ratio", uniqueness_ratio, 0, 100);
  RequireRange("speckle_window_size", speckle_window_size, 0, 1e6);
  RequireRange("speckle_range_px", speckle_range_px, 0.0, 64.0);
  if (!(wls_lambda > 0.0)) Invalid("wls_lambda", "a positive number");
  if (!(wls_sigma_color > 0.0)) Invalid("wls_sigma_color", "a positive number");
  RequireRange("subpixel_iterations", subpixel_iterations, 0, 20);
  RequireRange("subpixel_radius", subpixel_radius, 1, 16);
  if (!(confidence_sigma_px > 0.0)) Invalid("confidence_sigma_px", "a positive number");
  RequireRange("confidence_radius", confidence_radius, 1, 32);
  RequireRange("normal_radius", normal_radius, 1, 64);
  RequireRange("normal_min_valid_fraction", normal_min_valid_fraction, 0.0, 1.0);
  RequireRange("plane_downsample", plane_downsample, 1, 8);
  RequireRange("plane_seed_stride", plane_seed_stride, 2, 256);
  RequireRange("plane_seed_radius", plane_seed_radius, 1, 15);
  RequireRange("plane_seed_min_score", plane_seed_min_score, -1.0, 1.0);
  RequireRange("plane_subpixel_iterations", plane_subpixel_iterations, -1, 20);
  RequireRange("plane_sample_stride", plane_sample_stride, 1, 64);
  RequireRange("ransac_iterations", ransac_iterations, 1, 100000);
  if (!(ransac_threshold > 0.0)) Invalid("ransac_threshold", "a positive number");
  if (!(ransac_confidence > 0.0 && ransac_confidence <= 1.0)) {
    Invalid("ransac_confidence", "a probability in (0, 1]");
  }
  RequireRange("photometric_iterations", photometric_iterations, 0, 100);
  RequireRange("plane_off_plane_cell_px", plane_off_plane_cell_px, 4, 512);
  RequireRange("plane_off_plane_max_sigma", plane_off_plane_max_sigma, 0, 100);
  RequireRange("min_valid_ratio", min_valid_ratio, 0.0, 1.0);
  RequireRange("min_inlier_ratio", min_inlier_ratio, 0.0, 1.0);
  if (!(max_rms_px > 0.0)) Invalid("max_rms_px", "a positive number");
}

void StereoOptions::DisparityRange(const StereoRig& rig, int* min_disparity_px,
                                   int* num_disparities_px) const {
  if (num_disparities > 0) {
    *min_disparity_px = min_disparity;
    *num_disparities_px = num_disparities;
    return;
  }
  const double focal_baseline = rig.fx * rig.baseline_m;
  // One pixel of margin on each side for sub-pixel interpolation at the range ends.
  const int low = std::max(0, static_cast<int>(std::floor(focal_baseline / max_depth_m)) - 1);
  const int high = static_cast<int>(std::ceil(focal_baseline / min_depth_m)) + 1;
  *min_disparity_px = low;
  *num_disparities_px = std::max(16, (high - low + 15) / 16 * 16);
}

nlohmann::ordered_json StereoOptionsToJson(const StereoOptions& o) {
  nlohmann::ordered_json j;
  j["mode"] = ToString(o.mode);
  j["min_depth_m"] = o.min_depth_m;
  j["max_depth_m"] = o.max_depth_m;
  j["min_disparity"] = o.min_disparity;
  j["num_disparities"] = o.num_disparities;
  j["block_size"] = o.block_size;
  j["p1_factor"] = o.p1_factor;
  j["p2_factor"] = o.p2_factor;
  j["pre_filter_cap"] = o.pre_filter_cap;
  j["uniqueness_ratio"] = o.uniqueness_ratio;
  j["disp12_max_diff"] = o.disp12_max_diff;
  j["speckle_window_size"] = o.speckle_window_size;
  j["speckle_range_px"] = o.speckle_range_px;
  j["wls_filter"] = o.wls_filter;
  j["wls_lambda"] = o.wls_lambda;
  j["wls_sigma_color"] = o.wls_sigma_color;
  j["subpixel_iterations"] = o.subpixel_iterations;
  j["subpixel_radius"] = o.subpixel_radius;
  j["confidence_sigma_px"] = o.confidence_sigma_px;
  j["confidence_radius"] = o.confidence_radius;
  j["normal_radius"] = o.normal_radius;
  j["normal_min_valid_fraction"] = o.normal_min_valid_fraction;
  j["plane_space"] = ToString(o.plane_space);
  j["plane_seed"] = ToString(o.plane_seed);
  j["plane_seed_stride"] = o.plane_seed_stride;
  j["plane_seed_radius"] = o.plane_seed_radius;
  j["plane_seed_min_score"] = o.plane_seed_min_score;
  j["plane_downsample"] = o.plane_downsample;
  j["plane_subpixel_iterations"] = o.plane_subpixel_iterations;
  j["plane_sample_stride"] = o.plane_sample_stride;
  j["ransac_iterations"] = o.ransac_iterations;
  j["ransac_threshold"] = o.ransac_threshold;
  j["ransac_confidence"] = o.ransac_confidence;
  j["ransac_seed"] = o.ransac_seed;
  j["plane_photometric_refinement"] = o.plane_photometric_refinement;
  j["photometric_iterations"] = o.photometric_iterations;
  j["plane_off_plane_cell_px"] = o.plane_off_plane_cell_px;
  j["plane_off_plane_max_sigma"] = o.plane_off_plane_max_sigma;
  j["min_valid_ratio"] = o.min_valid_ratio;
  j["min_inlier_ratio"] = o.min_inlier_ratio;
  j["max_rms_px"] = o.max_rms_px;
  return j;
}

void StereoOptionsFromJson(const nlohmann::json& json, const std::string& context,
                           StereoOptions* o) {
  JsonObjectReader reader(json, context);
  std::string text;
  if (reader.Read("mode", &text)) o->mode = ParseSgbmMode(text, reader.context());
  reader.Read("min_depth_m", &o->min_depth_m);
  reader.Read("max_depth_m", &o->max_depth_m);
  reader.Read("min_disparity", &o->min_disparity);
  reader.Read("num_disparities", &o->num_disparities);
  reader.Read("block_size", &o->block_size);
  reader.Read("p1_factor", &o->p1_factor);
  reader.Read("p2_factor", &o->p2_factor);
  reader.Read("pre_filter_cap", &o->pre_filter_cap);
  reader.Read("uniqueness_ratio", &o->uniqueness_ratio);
  reader.Read("disp12_max_diff", &o->disp12_max_diff);
  reader.Read("speckle_window_size", &o->speckle_window_size);
  reader.Read("speckle_range_px", &o->speckle_range_px);
  reader.Read("wls_filter", &o->wls_filter);
  reader.Read("wls_lambda", &o->wls_lambda);
  reader.Read("wls_sigma_color", &o->wls_sigma_color);
  reader.Read("subpixel_iterations", &o->subpixel_iterations);
  reader.Read("subpixel_radius", &o->subpixel_radius);
  reader.Read("confidence_sigma_px", &o->confidence_sigma_px);
  reader.Read("confidence_radius", &o->confidence_radius);
  reader.Read("normal_radius", &o->normal_radius);
  reader.Read("normal_min_valid_fraction", &o->normal_min_valid_fraction);
  if (reader.Read("plane_space", &text)) {
    o->plane_space = ParsePlaneFitSpace(text, reader.context());
  }
  if (reader.Read("plane_seed", &text)) o->plane_seed = ParsePlaneSeed(text, reader.context());
  reader.Read("plane_seed_stride", &o->plane_seed_stride);
  reader.Read("plane_seed_radius", &o->plane_seed_radius);
  reader.Read("plane_seed_min_score", &o->plane_seed_min_score);
  reader.Read("plane_downsample", &o->plane_downsample);
  reader.Read("plane_subpixel_iterations", &o->plane_subpixel_iterations);
  reader.Read("plane_sample_stride", &o->plane_sample_stride);
  reader.Read("ransac_iterations", &o->ransac_iterations);
  reader.Read("ransac_threshold", &o->ransac_threshold);
  reader.Read("ransac_confidence", &o->ransac_confidence);
  reader.Read("ransac_seed", &o->ransac_seed);
  reader.Read("plane_photometric_refinement", &o->plane_photometric_refinement);
  reader.Read("photometric_iterations", &o->photometric_iterations);
  reader.Read("plane_off_plane_cell_px", &o->plane_off_plane_cell_px);
  reader.Read("plane_off_plane_max_sigma", &o->plane_off_plane_max_sigma);
  reader.Read("min_valid_ratio", &o->min_valid_ratio);
  reader.Read("min_inlier_ratio", &o->min_inlier_ratio);
  reader.Read("max_rms_px", &o->max_rms_px);
  reader.Finish();
}

}  // namespace pavemap
