#pragma once

// Options of the dense pavement map (fusion, filters, height above the road, damage), one
// struct per step, grouped in MappingOptions (the config section "mapping"). See
// docs/mapping.md for the model behind each number.

#include <nlohmann/json_fwd.hpp>
#include <string>

namespace pavemap {

struct FusionOptions {
  // Horizontal edge of a map cell in metres. Each cell holds one fused surface point (the
  // vertical extent of a cell adapts to the data, see docs/mapping.md).
  double voxel_size_m = 0.02;
  // Standard deviation of the disparity error in pixels; the depth error of a pixel is
  // sigma_z = depth^2 / (fx * baseline) * disparity_sigma_px and its weight is 1 / sigma_z^2.
  double disparity_sigma_px = 0.25;
  // Use every Nth pixel in u and v (1 = all). Pixels much smaller than a cell add little.
  int pixel_stride = 1;
  // The keyframe's normal map is fitted on the disparity averaged over blocks of this many
  // pixels square (1 = full resolution). Its 31-pixel window is far wider than a 2x2 block,
  // so the fused normals barely change, and the normal map costs a quarter.
  int normal_downsample = 2;
  // Depths outside [min_depth_m, max_depth_m] are ignored.
  double min_depth_m = 0.2;
  double max_depth_m = 40.0;
  // An observation joins the surface hypothesis of its cell whose height is within
  // gate_sigmas combined standard deviations (and at least min_gate_m); otherwise it starts
  // a new hypothesis (a mismatch, a car, a second surface).
  double gate_sigmas = 3.0;
  double min_gate_m = 0.03;
  // A cell must be covered, per view, by pixels whose ground footprints add up to at least
  // this share of its area (drops the biased rim of the mapped strip, see docs/mapping.md).
  double min_coverage = 0.5;
  // A fused point must be seen by at least this many keyframes (2 drops points seen once;
  // use 1 for a single stereo pair).
  int min_views = 2;
  // ... and carry at least this share of the views of its cell (the rest went to competing
  // hypotheses: the views disagree).
  double min_support_ratio = 0.6;
  // ... and its observations must agree: weighted chi^2 per observation about the mean at
  // most this (1 = exactly the modelled noise).
  double max_chi2_per_observation = 9.0;
  // Confidence = support * s^2 / (s^2 + sigma_fused^2) with s this reference (metres).
  double confidence_sigma_m = 0.01;
  // Memory bound: the map is held in square tiles of this edge (metres, horizontal) ...
  double tile_size_m = 8.0;
  // ... and a tile no keyframe has touched for this many keyframes is finished: filtered,
  // written out and released.
  int tile_retire_keyframes = 15;

  void Check() const;
};

struct OutlierFilterOptions {
  // PCL StatisticalOutlierRemoval: a point whose mean distance to its mean_k neighbours is
  // beyond mean + stddev_mul * stddev of all such distances is dropped. Off when mean_k = 0.
  int mean_k = 16;
  double stddev_mul = 2.5;

  void Check() const;
};

struct SurfaceFitOptions {
  // The road surface is fitted on a grid of this pitch (metres) ...
  double cell_size_m = 0.25;
  // ... each cell over the points of a square window of this edge centred on it (metres,
  // at most tile_size_m). Wider than the largest pothole, so damage is an outlier to it.
  double window_size_m = 2.0;
  // 1: plane, 2: quadratic surface.
  int order = 2;
  // Fewer points than this in a window: no surface there (its points get no height and are
  // dropped).
  int min_points = 30;
  // Tukey biweight scale: c = tukey_c * robust sigma of the residuals, at least min_tukey_c_m.
  double tukey_c = 4.685;
  double min_tukey_c_m = 0.015;
  // Scale of the first iterations, before a robust sigma is known (metres).
  double initial_tukey_c_m = 0.05;
  int iterations = 8;
  // Neighbouring cell surfaces that disagree by more than this at a point (a kerb between
  // them) are not blended: the point takes the one it is closest to (metres).
  double step_threshold_m = 0.05;
  // At most this many points per window enter the fit (deterministic subsampling). A
  // 6-coefficient fit over 300 points has a centre-height standard error of ~0.14 sigma
  // (~1 mm); 1200 cost 4x the time for the same map (results/speed_map.md).
  int max_fit_points = 300;
  // Heights (and the points with them) are averaged over this radius (metres, 0 = off),
  // weighted by each point's fused precision: stereo errors are correlated over a matching
  // block, so neighbouring cells of one view are not independent and per-cell fusion alone
  // leaves cm-level noise. Trades horizontal resolution (~ the radius) for vertical: 4 cm
  // keeps a small pothole's floor (15-20 cm across) from being averaged with its rim; 8 cm
  // underestimated such depths by up to 1.4 cm at 5.5 m (results/mapping_smoothing.md, 11
  // flight stretches).
  double smoothing_radius_m = 0.04;

  void Check() const;
};

struct DamageOptions {
  // Points whose height is below this (metres, negative) are damage candidates ...
  double depth_threshold_m = -0.015;
  // ... gathered on a grid of this pitch (metres) and joined 8-connectedly ...
  double cell_size_m = 0.02;
  // ... into regions; regions smaller than this (m^2) are dropped.
  double min_area_m2 = 0.02;
  // Points seen by fewer keyframes are no evidence of damage. 2 = every fused point (the
  // fusion's min_views): the significance test below already weighs thin coverage, since its
  // noise comes from the same points, and the enclosure test the strip's ragged edges. 3 lost
  // a pothole at a flight's start: with the VO's keyframes (~0.5 m apart at 5.5 m) the
  // first metres of road are seen by only two (results/mapping_min_observations.md).
  int min_observations = 2;
  // A candidate's max depth is the deepest of its cells' depths averaged over a disc of this
  // radius (metres): the maximum of raw noisy cells would overstate it by ~2 sigma.
  double max_depth_radius_m = 0.05;
  // The deepest disc mean still reads deep by the maximum of the disc-level noise over the
  // floor (+0.3 cm at 5.5 m, +0.7 cm at 7 m: results/mapping_depth_bias.md). true: subtract
  // the same maximum measured on the intact road next to the candidate (the floor's shape
  // moved there, DamageCandidate::max_depth_noise_m); false: report the raw maximum.
  bool subtract_noise_maximum = true;
  // Enclosure: a cell is evidence only when, in each of 8 directions, the map has a point
  // between border_margin_m and border_margin_m + enclosure_reach_m from it (metres;
  // border_margin_m = 0: off). The map's outer rim is biased low (one-sided depth errors, a
  // one-sided surface fit) and the strip's edge is not a depression surrounded by road; the
  // reach (more than the widest pothole) lets rays cross a pothole's own unmapped (shadowed)
  // floor. A region needs min_area_m2 of such cells.
  double border_margin_m = 0.15;
  double enclosure_reach_m = 1.0;
  // Significance: the local height noise sigma is estimated per square block of this edge
  // (metres) from the heights ABOVE the road (1.4826 x their median over the 3 x 3 blocks
  // around a region), which damage cannot inflate ...
  double noise_block_m = 0.5;
  // ... and a region is a candidate only when its mean depth is at least this many sigma ...
  double min_mean_depth_sigmas = 3.5;
  // ... and its max depth at least this many (stereo errors are correlated over ~10-20 cm,
  // so a noise blob can be as large as a small pothole: depth relative to the noise, not
  // area, separates them; see docs/mapping.md for the measured margins).
  double min_max_depth_sigmas = 4.5;

  void Check() const;
};

// Photometric sub-pixel refinement of the SGBM disparity (mapping/disparity_refinement.h).
struct DisparityRefinementOptions {
  // Half-size of the window (pixels; 0 = off, the default: on the synthetic flights it
  // raised the disparity RMS from 0.16 to 0.22 px, see results/mapping.md).
  int radius = 0;
  int iterations = 4;
  // A pixel whose total update exceeds this (pixels) keeps the SGBM value (a bad start).
  double max_change_px = 1.0;
  // Mean squared x-gradient of the window (8-bit grey levels per pixel, squared) below
  // this: texture too weak to refine; the SGBM value is kept.
  double min_gradient_energy = 4.0;

  void Check() const;
};

struct MappingOptions {
  DisparityRefinementOptions refinement;
  FusionOptions fusion;
  OutlierFilterOptions outliers;
  SurfaceFitOptions surface;
  DamageOptions damage;

  void Check() const;
};

nlohmann::ordered_json MappingOptionsToJson(const MappingOptions& options);
// `context` names the source, e.g. "config.json: section 'mapping'"; unknown keys are errors.
void MappingOptionsFromJson(const nlohmann::json& json, const std::string& context,
                            MappingOptions* options);

}  // namespace pavemap
