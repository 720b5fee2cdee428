#include "mapping/mapping_options.h"

#include <cmath>
#include <nlohmann/json.hpp>
#include <stdexcept>

#include "core/json_fields.h"

namespace pavemap {
namespace {

void Require(bool condition, const char* section, const char* field, const char* expected,
             double value) {
  if (!condition) {
    throw std::invalid_argument(std::string("mapping.") + section + "." + field + ": expected " +
                                expected + ", got " + std::to_string(value));
  }
}

}  // namespace

void FusionOptions::Check() const {
  Require(voxel_size_m > 0.0 && voxel_size_m <= 1.0, "fusion", "voxel_size_m", "(0, 1] m",
          voxel_size_m);
  Require(disparity_sigma_px > 0.0, "fusion", "disparity_sigma_px", "> 0", disparity_sigma_px);
  Require(pixel_stride >= 1, "fusion", "pixel_stride", ">= 1", pixel_stride);
  Require(normal_downsample >= 1, "fusion", "normal_downsample", ">= 1", normal_downsample);
  Require(min_depth_m > 0.0, "fusion", "min_depth_m", "> 0", min_depth_m);
  Require(max_depth_m > min_depth_m, "fusion", "max_depth_m", "> min_depth_m", max_depth_m);
  Require(gate_sigmas > 0.0, "fusion", "gate_sigmas", "> 0", gate_sigmas);
  Require(min_gate_m >= 0.0, "fusion", "min_gate_m", ">= 0", min_gate_m);
  Require(min_coverage >= 0.0, "fusion", "min_coverage", ">= 0", min_coverage);
  Require(min_views >= 1, "fusion", "min_views", ">= 1", min_views);
  Require(min_support_ratio >= 0.0 && min_support_ratio <= 1.0, "fusion", "min_support_ratio",
          "[0, 1]", min_support_ratio);
  Require(max_chi2_per_observation > 0.0, "fusion", "max_chi2_per_observation", "> 0",
          max_chi2_per_observation);
  Require(confidence_sigma_m > 0.0, "fusion", "confidence_sigma_m", "> 0", confidence_sigma_m);
  Require(tile_size_m >= 10.0 * voxel_size_m, "fusion", "tile_size_m", ">= 10 voxels",
          tile_size_m);
  Require(tile_size_m / voxel_size_m < 1 << 20, "fusion", "tile_size_m",
          "< 2^20 voxels across", tile_size_m);
  Require(tile_retire_keyframes >= 1, "fusion", "tile_retire_keyframes", ">= 1",
          tile_retire_keyframes);
}

void OutlierFilterOptions::Check() const {
  Require(mean_k >= 0, "outliers", "mean_k", ">= 0", mean_k);
  Require(stddev_mul > 0.0, "outliers", "stddev_mul", "> 0", stddev_mul);
}

void SurfaceFitOptions::Check() const {
  Require(cell_size_m > 0.0, "surface", "cell_size_m", "> 0", cell_size_m);
  Require(window_size_m >= cell_size_m, "surface", "window_size_m", ">= cell_size_m",
          window_size_m);
  Require(order == 1 || order == 2, "surface", "order", "1 or 2", order);
  Require(min_points >= 6, "surface", "min_points", ">= 6", min_points);
  Require(tukey_c > 0.0, "surface", "tukey_c", "> 0", tukey_c);
  Require(min_tukey_c_m > 0.0, "surface", "min_tukey_c_m", "> 0", min_tukey_c_m);
  Require(initial_tukey_c_m > 0.0, "surface", "initial_tukey_c_m", "> 0", initial_tukey_c_m);
  Require(iterations >= 1, "surface", "iterations", ">= 1", iterations);
  Require(step_threshold_m > 0.0, "surface", "step_threshold_m", "> 0", step_threshold_m);
  Require(smoothing_radius_m >= 0.0 && smoothing_radius_m < window_size_m, "surface",
          "smoothing_radius_m", "[0, window_size_m)", smoothing_radius_m);
  Require(max_fit_points >= min_points, "surface", "max_fit_points", ">= min_points",
          max_fit_points);
}

void DamageOptions::Check() const {
  Require(depth_threshold_m < 0.0, "damage", "depth_threshold_m", "< 0 (below the road)",
          depth_threshold_m);
  Require(cell_size_m > 0.0, "damage", "cell_size_m", "> 0", cell_size_m);
  Require(min_area_m2 >= 0.0, "damage", "min_area_m2", ">= 0", min_area_m2);
  Require(min_observations >= 1, "damage", "min_observations", ">= 1", min_observations);
  Require(max_depth_radius_m >= 0.0, "damage", "max_depth_radius_m", ">= 0", max_depth_radius_m);
  Require(border_margin_m >= 0.0, "damage", "border_margin_m", ">= 0", border_margin_m);
  Require(enclosure_reach_m >= 0.0, "damage", "enclosure_reach_m", ">= 0", enclosure_reach_m);
  Require(noise_block_m > 0.0, "damage", "noise_block_m", "> 0", noise_block_m);
  Require(min_mean_depth_sigmas >= 0.0, "damage", "min_mean_depth_sigmas", ">= 0",
          min_mean_depth_sigmas);
  Require(min_max_depth_sigmas >= 0.0, "damage", "min_max_depth_sigmas", ">= 0",
          min_max_depth_sigmas);
}

void DisparityRefinementOptions::Check() const {
  Require(radius >= 0, "refinement", "radius", ">= 0", radius);
  Require(iterations >= 0, "refinement", "iterations", ">= 0", iterations);
  Require(max_change_px > 0.0, "refinement", "max_change_px", "> 0", max_change_px);
  Require(min_gradient_energy >= 0.0, "refinement", "min_gradient_energy", ">= 0",
          min_gradient_energy);
}

void MappingOptions::Check() const {
  refinement.Check();
  fusion.Check();
  outliers.Check();
  surface.Check();
  damage.Check();
  if (surface.window_size_m > fusion.tile_size_m) {
    throw std::invalid_argument(
        "mapping.surface.window_size_m: expected at most mapping.fusion.tile_size_m (" +
        std::to_string(fusion.tile_size_m) + "), got " + std::to_string(surface.window_size_m));
  }
}

nlohmann::ordered_json MappingOptionsToJson(const MappingOptions& options) {
  nlohmann::ordered_json fusion;
  const FusionOptions& f = options.fusion;
  fusion["voxel_size_m"] = f.voxel_size_m;
  fusion["disparity_sigma_px"] = f.disparity_sigma_px;
  fusion["pixel_stride"] = f.pixel_stride;
  fusion["normal_downsample"] = f.normal_downsample;
  fusion["min_depth_m"] = f.min_depth_m;
  fusion["max_depth_m"] = f.max_depth_m;
  fusion["gate_sigmas"] = f.gate_sigmas;
  fusion["min_gate_m"] = f.min_gate_m;
  fusion["min_coverage"] = f.min_coverage;
  fusion["min_views"] = f.min_views;
  fusion["min_support_ratio"] = f.min_support_ratio;
  fusion["max_chi2_per_observation"] = f.max_chi2_per_observation;
  fusion["confidence_sigma_m"] = f.confidence_sigma_m;
  fusion["tile_size_m"] = f.tile_size_m;
  fusion["tile_retire_keyframes"] = f.tile_retire_keyframes;

  nlohmann::ordered_json outliers;
  outliers["mean_k"] = options.outliers.mean_k;
  outliers["stddev_mul"] = options.outliers.stddev_mul;

  nlohmann::ordered_json surface;
  const SurfaceFitOptions& s = options.surface;
  surface["cell_size_m"] = s.cell_size_m;
  surface["window_size_m"] = s.window_size_m;
  surface["order"] = s.order;
  surface["min_points"] = s.min_points;
  surface["tukey_c"] = s.tukey_c;
  surface["min_tukey_c_m"] = s.min_tukey_c_m;
  surface["initial_tukey_c_m"] = s.initial_tukey_c_m;
  surface["iterations"] = s.iterations;
  surface["step_threshold_m"] = s.step_threshold_m;
  surface["max_fit_points"] = s.max_fit_points;
  surface["smoothing_radius_m"] = s.smoothing_radius_m;

  nlohmann::ordered_json damage;
  const DamageOptions& d = options.damage;
  damage["depth_threshold_m"] = d.depth_threshold_m;
  damage["cell_size_m"] = d.cell_size_m;
  damage["min_area_m2"] = d.min_area_m2;
  damage["min_observations"] = d.min_observations;
  damage["max_depth_radius_m"] = d.max_depth_radius_m;
  damage["subtract_noise_maximum"] = d.subtract_noise_maximum;
  damage["border_margin_m"] = d.border_margin_m;
  damage["enclosure_reach_m"] = d.enclosure_reach_m;
  damage["noise_block_m"] = d.noise_block_m;
  damage["min_mean_depth_sigmas"] = d.min_mean_depth_sigmas;
  damage["min_max_depth_sigmas"] = d.min_max_depth_sigmas;

  nlohmann::ordered_json refinement;
  refinement["radius"] = options.refinement.radius;
  refinement["iterations"] = options.refinement.iterations;
  refinement["max_change_px"] = options.refinement.max_change_px;
  refinement["min_gradient_energy"] = options.refinement.min_gradient_energy;

  nlohmann::ordered_json j;
  j["refinement"] = refinement;
  j["fusion"] = fusion;
  j["outliers"] = outliers;
  j["surface"] = surface;
  j["damage"] = damage;
  return j;
}

void MappingOptionsFromJson(const nlohmann::json& json, const std::string& context,
                            MappingOptions* options) {
  JsonObjectReader reader(json, context);
  if (const nlohmann::json* section = reader.Take("refinement")) {
    JsonObjectReader r(*section, context + ".refinement");
    r.Read("radius", &options->refinement.radius);
    r.Read("iterations", &options->refinement.iterations);
    r.Read("max_change_px", &options->refinement.max_change_px);
    r.Read("min_gradient_energy", &options->refinement.min_gradient_energy);
    r.Finish();
  }
  if (const nlohmann::json* section = reader.Take("fusion")) {
    JsonObjectReader r(*section, context + ".fusion");
    FusionOptions& f = options->fusion;
    r.Read("voxel_size_m", &f.voxel_size_m);
    r.Read("disparity_sigma_px", &f.disparity_sigma_px);
    r.Read("pixel_stride", &f.pixel_stride);
    r.Read("normal_downsample", &f.normal_downsample);
    r.Read("min_depth_m", &f.min_depth_m);
    r.Read("max_depth_m", &f.max_depth_m);
    r.Read("gate_sigmas", &f.gate_sigmas);
    r.Read("min_gate_m", &f.min_gate_m);
    r.Read("min_coverage", &f.min_coverage);
    r.Read("min_views", &f.min_views);
    r.Read("min_support_ratio", &f.min_support_ratio);
    r.Read("max_chi2_per_observation", &f.max_chi2_per_observation);
    r.Read("confidence_sigma_m", &f.confidence_sigma_m);
    r.Read("tile_size_m", &f.tile_size_m);
    r.Read("tile_retire_keyframes", &f.tile_retire_keyframes);
    r.Finish();
  }
  if (const nlohmann::json* section = reader.Take("outliers")) {
    JsonObjectReader r(*section, context + ".outliers");
    r.Read("mean_k", &options->outliers.mean_k);
    r.Read("stddev_mul", &options->outliers.stddev_mul);
    r.Finish();
  }
  if (const nlohmann::json* section = reader.Take("surface")) {
    JsonObjectReader r(*section, context + ".surface");
    SurfaceFitOptions& s = options->surface;
    r.Read("cell_size_m", &s.cell_size_m);
    r.Read("window_size_m", &s.window_size_m);
    r.Read("order", &s.order);
    r.Read("min_points", &s.min_points);
    r.Read("tukey_c", &s.tukey_c);
    r.Read("min_tukey_c_m", &s.min_tukey_c_m);
    r.Read("initial_tukey_c_m", &s.initial_tukey_c_m);
    r.Read("iterations", &s.iterations);
    r.Read("step_threshold_m", &s.step_threshold_m);
    r.Read("max_fit_points", &s.max_fit_points);
    r.Read("smoothing_radius_m", &s.smoothing_radius_m);
    r.Finish();
  }
  if (const nlohmann::json* section = reader.Take("damage")) {
    JsonObjectReader r(*section, context + ".damage");
    DamageOptions& d = options->damage;
    r.Read("depth_threshold_m", &d.depth_threshold_m);
    r.Read("cell_size_m", &d.cell_size_m);
    r.Read("min_area_m2", &d.min_area_m2);
    r.Read("min_observations", &d.min_observations);
    r.Read("max_depth_radius_m", &d.max_depth_radius_m);
    r.Read("subtract_noise_maximum", &d.subtract_noise_maximum);
    r.Read("border_margin_m", &d.border_margin_m);
    r.Read("enclosure_reach_m", &d.enclosure_reach_m);
    r.Read("noise_block_m", &d.noise_block_m);
    r.Read("min_mean_depth_sigmas", &d.min_mean_depth_sigmas);
    r.Read("min_max_depth_sigmas", &d.min_max_depth_sigmas);
    r.Finish();
  }
  reader.Finish();
}

}  // namespace pavemap
