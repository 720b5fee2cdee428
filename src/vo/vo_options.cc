#include "vo/vo_options.h"

#include <cmath>
#include <nlohmann/json.hpp>
#include <stdexcept>

#include "core/json_fields.h"

namespace pavemap {
namespace {

void RequirePositive(const char* field, double value) {
  if (!(value > 0.0) || !std::isfinite(value)) {
    throw std::invalid_argument(std::string("field '") + field +
                                "': expected a positive number, got " + std::to_string(value));
  }
}

void RequireNonNegative(const char* field, double value) {
  if (!(value >= 0.0) || !std::isfinite(value)) {
    throw std::invalid_argument(std::string("field '") + field +
                                "': expected a number >= 0, got " + std::to_string(value));
  }
}

}  // namespace

void VoOptions::Check() const {
  features.Check();
  stereo.Check();
  RequireNonNegative("normal_weight", normal_weight);
  RequirePositive("normal_huber", normal_huber);
  RequirePositive("normal_window_keyframes", normal_window_keyframes);
  if (normal_noise_keyframes < 8) {
    throw std::invalid_argument("field 'normal_noise_keyframes': expected an integer >= 8, got " +
                                std::to_string(normal_noise_keyframes));
  }
  RequirePositive("chi2_stereo", chi2_stereo);
  RequirePositive("chi2_mono", chi2_mono);
  if (!(stereo_disparity_weight >= 0.0 && stereo_disparity_weight <= 100.0)) {
    throw std::invalid_argument("field 'stereo_disparity_weight': expected 0..100");
  }
  if (alignment_half_window_px < 2 || alignment_half_window_px > 10) {
    throw std::invalid_argument("field 'alignment_half_window_px': expected 2..10, got " +
                                std::to_string(alignment_half_window_px));
  }
  RequirePositive("pose_rounds", pose_rounds);
  RequirePositive("pose_iterations", pose_iterations);
  RequirePositive("search_radius_px", search_radius_px);
  RequirePositive("wide_search_radius_px", wide_search_radius_px);
  RequirePositive("max_match_distance", max_match_distance);
  RequirePositive("match_ratio", match_ratio);
  RequirePositive("min_matches_without_pnp", min_matches_without_pnp);
  RequirePositive("pnp_reprojection_px", pnp_reprojection_px);
  RequirePositive("pnp_iterations", pnp_iterations);
  RequirePositive("min_tracking_inliers", min_tracking_inliers);
  RequirePositive("min_init_stereo_points", min_init_stereo_points);
  RequirePositive("reinit_after_lost_frames", reinit_after_lost_frames);
  RequirePositive("local_map_keyframes", local_map_keyframes);
  RequirePositive("keyframe_tracked_ratio", keyframe_tracked_ratio);
  RequirePositive("keyframe_max_frames", keyframe_max_frames);
  RequirePositive("keyframe_max_distance_m", keyframe_max_distance_m);
  RequirePositive("keyframe_max_rotation_deg", keyframe_max_rotation_deg);
  RequirePositive("keyframe_min_tracked", keyframe_min_tracked);
  RequirePositive("max_new_landmark_depth_m", max_new_landmark_depth_m);
  RequirePositive("local_window_keyframes", local_window_keyframes);
  RequirePositive("max_fixed_keyframes", max_fixed_keyframes);
  RequirePositive("min_covisible_landmarks", min_covisible_landmarks);
  RequirePositive("local_ba_iterations", local_ba_iterations);
  RequirePositive("cull_min_found_ratio", cull_min_found_ratio);
  if (match_ratio > 1.0) throw std::invalid_argument("field 'match_ratio': expected <= 1");
  if (keyframe_tracked_ratio > 1.0) {
    throw std::invalid_argument("field 'keyframe_tracked_ratio': expected <= 1");
  }
  if (cull_min_found_ratio > 1.0) {
    throw std::invalid_argument("field 'cull_min_found_ratio': expected <= 1");
  }
  if (max_match_distance > 256) {
    throw std::invalid_argument("field 'max_match_distance': expected <= 256");
  }
  if (local_window_keyframes < 2) {
    throw std::invalid_argument("field 'local_window_keyframes': expected >= 2");
  }
}

nlohmann::ordered_json VoOptionsToJson(const VoOptions& options) {
  nlohmann::ordered_json j;
  j["features"] = FeatureOptionsToJson(options.features);
  j["stereo"] = StereoMatchOptionsToJson(options.stereo);
  j["normal_weight"] = options.normal_weight;
  j["normal_huber"] = options.normal_huber;
  j["normal_window_keyframes"] = options.normal_window_keyframes;
  j["normal_weight_mode"] = ToString(options.normal_weight_mode);
  j["normal_noise_keyframes"] = options.normal_noise_keyframes;
  j["chi2_stereo"] = options.chi2_stereo;
  j["chi2_mono"] = options.chi2_mono;
  j["stereo_disparity_weight"] = options.stereo_disparity_weight;
  j["align_tracked_features"] = options.align_tracked_features;
  j["alignment_half_window_px"] = options.alignment_half_window_px;
  j["alignment_normalize_gain"] = options.alignment_normalize_gain;
  j["pose_rounds"] = options.pose_rounds;
  j["pose_iterations"] = options.pose_iterations;
  j["search_radius_px"] = options.search_radius_px;
  j["wide_search_radius_px"] = options.wide_search_radius_px;
  j["max_match_distance"] = options.max_match_distance;
  j["match_ratio"] = options.match_ratio;
  j["min_matches_without_pnp"] = options.min_matches_without_pnp;
  j["pnp_reprojection_px"] = options.pnp_reprojection_px;
  j["pnp_iterations"] = options.pnp_iterations;
  j["min_tracking_inliers"] = options.min_tracking_inliers;
  j["min_init_stereo_points"] = options.min_init_stereo_points;
  j["reinit_after_lost_frames"] = options.reinit_after_lost_frames;
  j["local_map_keyframes"] = options.local_map_keyframes;
  j["keyframe_tracked_ratio"] = options.keyframe_tracked_ratio;
  j["keyframe_max_frames"] = options.keyframe_max_frames;
  j["keyframe_max_distance_m"] = options.keyframe_max_distance_m;
  j["keyframe_max_rotation_deg"] = options.keyframe_max_rotation_deg;
  j["keyframe_min_tracked"] = options.keyframe_min_tracked;
  j["max_new_landmark_depth_m"] = options.max_new_landmark_depth_m;
  j["local_window_keyframes"] = options.local_window_keyframes;
  j["max_fixed_keyframes"] = options.max_fixed_keyframes;
  j["min_covisible_landmarks"] = options.min_covisible_landmarks;
  j["local_ba_iterations"] = options.local_ba_iterations;
  j["cull_min_found_ratio"] = options.cull_min_found_ratio;
  j["record_frame_observations"] = options.record_frame_observations;
  return j;
}

void VoOptionsFromJson(const nlohmann::json& json, const std::string& context, VoOptions* options) {
  JsonObjectReader reader(json, context);
  if (const nlohmann::json* section = reader.Take("features")) {
    FeatureOptionsFromJson(*section, context + ": 'features'", &options->features);
  }
  if (const nlohmann::json* section = reader.Take("stereo")) {
    StereoMatchOptionsFromJson(*section, context + ": 'stereo'", &options->stereo);
  }
  reader.Read("normal_weight", &options->normal_weight);
  reader.Read("normal_huber", &options->normal_huber);
  reader.Read("normal_window_keyframes", &options->normal_window_keyframes);
  std::string mode;
  if (reader.Read("normal_weight_mode", &mode)) {
    options->normal_weight_mode = ParseNormalWeightMode(mode, context + ": field 'normal_weight_mode'");
  }
  reader.Read("normal_noise_keyframes", &options->normal_noise_keyframes);
  reader.Read("chi2_stereo", &options->chi2_stereo);
  reader.Read("chi2_mono", &options->chi2_mono);
  reader.Read("stereo_disparity_weight", &options->stereo_disparity_weight);
  reader.Read("align_tracked_features", &options->align_tracked_features);
  reader.Read("alignment_half_window_px", &options->alignment_half_window_px);
  reader.Read("alignment_normalize_gain", &options->alignment_normalize_gain);
  reader.Read("pose_rounds", &options->pose_rounds);
  reader.Read("pose_iterations", &options->pose_iterations);
  reader.Read("search_radius_px", &options->search_radius_px);
  reader.Read("wide_search_radius_px", &options->wide_search_radius_px);
  reader.Read("max_match_distance", &options->max_match_distance);
  reader.Read("match_ratio", &options->match_ratio);
  reader.Read("min_matches_without_pnp", &options->min_matches_without_pnp);
  reader.Read("pnp_reprojection_px", &options->pnp_reprojection_px);
  reader.Read("pnp_iterations", &options->pnp_iterations);
  reader.Read("min_tracking_inliers", &options->min_tracking_inliers);
  reader.Read("min_init_stereo_points", &options->min_init_stereo_points);
  reader.Read("reinit_after_lost_frames", &options->reinit_after_lost_frames);
  reader.Read("local_map_keyframes", &options->local_map_keyframes);
  reader.Read("keyframe_tracked_ratio", &options->keyframe_tracked_ratio);
  reader.Read("keyframe_max_frames", &options->keyframe_max_frames);
  reader.Read("keyframe_max_distance_m", &options->keyframe_max_distance_m);
  reader.Read("keyframe_max_rotation_deg", &options->keyframe_max_rotation_deg);
  reader.Read("keyframe_min_tracked", &options->keyframe_min_tracked);
  reader.Read("max_new_landmark_depth_m", &options->max_new_landmark_depth_m);
  reader.Read("local_window_keyframes", &options->local_window_keyframes);
  reader.Read("max_fixed_keyframes", &options->max_fixed_keyframes);
  reader.Read("min_covisible_landmarks", &options->min_covisible_landmarks);
  reader.Read("local_ba_iterations", &options->local_ba_iterations);
  reader.Read("cull_min_found_ratio", &options->cull_min_found_ratio);
  reader.Read("record_frame_observations", &options->record_frame_observations);
  reader.Finish();
}

}  // namespace pavemap
