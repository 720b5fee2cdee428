#pragma once

// Options of the stereo stage (config section "stereo"). Defaults are tuned for the 824x449
// downward-looking road rig with a 5 cm baseline flown at 2-10 m; results/stereo.md has the
// measurements behind them.

#include <nlohmann/json_fwd.hpp>
#include <string>

#include "core/stereo_rig.h"

namespace pavemap {

// cv::StereoSGBM modes. Chosen by benchmark (benchmarks/stereo, results/stereo.md).
enum class SgbmMode {
  kSgbm,      // 5 directions, single pass
  kHh,        // full 8 directions (slowest, memory hungry)
  kSgbm3Way,  // 3-way, parallel over row stripes
  kHh4,       // 4 directions
};
const char* ToString(SgbmMode mode);
// Throws InputError naming `context` for an unknown name.
SgbmMode ParseSgbmMode(const std::string& name, const std::string& context);

// Which space the per-frame ground plane is fitted in.
enum class PlaneFitSpace {
  // disparity = a*u + b*v + c (exact for a plane seen by a rectified pair). Disparity noise is
  // nearly uniform over the image, depth noise grows with Z^2, so this is the better estimator.
  kDisparity,
  // Total least squares (SVD) on the back-projected 3-D points.
  kMetric,
};
const char* ToString(PlaneFitSpace space);
PlaneFitSpace ParsePlaneFitSpace(const std::string& name, const std::string& context);

// Where the per-frame ground plane's first estimate (before the photometric refinement)
// comes from.
enum class PlaneSeed {
  // Sparse stereo: a grid of textured left pixels matched along their row of the right
  // image (ZNCC), RANSAC in disparity space. ~1 ms instead of a dense SGBM; a frame whose
  // sparse fit or photometric step fails falls back to kSgbm.
  kSparse,
  // SGBM on the pair downsampled by plane_downsample (dense work on every frame).
  kSgbm,
};
const char* ToString(PlaneSeed seed);
PlaneSeed ParsePlaneSeed(const std::string& name, const std::string& context);

struct StereoOptions {
  // --- Dense disparity (cv::StereoSGBM) ---
  // SGBM variant.
  SgbmMode mode = SgbmMode::kSgbm3Way;
  // Range of scene depths (metres along the optical axis) that the search range must cover:
  // altitude range of the flight plus margin for tilt. min_disparity/num_disparities follow
  // from fx*baseline/depth unless set explicitly below.
  double min_depth_m = 1.5;
  double max_depth_m = 15.0;
  // Explicit search range; used when num_disparities > 0 (then min_disparity is the first
  // disparity searched, num_disparities a multiple of 16).
  int min_disparity = 0;
  int num_disparities = 0;
  // Matching block size (odd, 1-11).
  int block_size = 5;
  // SGM smoothness penalties, per channel and block pixel: P1 = p1_factor*block_size^2.
  int p1_factor = 8;
  int p2_factor = 32;
  // Prefilter clip of the x-derivative used by the matching cost.
  int pre_filter_cap = 31;
  // Best cost must beat the second best by this percentage.
  int uniqueness_ratio = 5;
  // Left-right consistency check: maximum allowed difference in pixels (< 0 disables).
  int disp12_max_diff = 1;
  // Speckle filter: blobs smaller than this (pixels) with disparity variation within
  // speckle_range_px are removed (0 disables).
  int speckle_window_size = 100;
  double speckle_range_px = 1.0;  // resolution 1/16 px
  // Edge-preserving WLS post-filter of opencv_contrib ximgproc (needs the right-view
  // disparity, doubling the matching cost). Off: it did not help the map, see results/stereo.md.
  bool wls_filter = false;
  double wls_lambda = 8000.0;
  double wls_sigma_color = 1.5;

  // Sub-pixel refinement after SGBM: Gauss-Newton iterations of a window-wise Lucas-Kanade
  // fit along x (with a brightness offset), on a (2*subpixel_radius+1)^2 window. Removes the
  // pixel locking of SGBM's parabola fit, which at 3-7 px disparity dominates the normal
  // map's error. 0 disables.
  int subpixel_iterations = 2;
  int subpixel_radius = 3;

  // --- Confidence ---
  // Local disparity standard deviation (pixels) at which confidence falls to exp(-1/2).
  double confidence_sigma_px = 0.5;
  // Half size of the window used for the confidence statistics.
  int confidence_radius = 2;

  // --- Normal map ---
  // Half size of the window of the local plane fit (window = 2*r+1 square).
  int normal_radius = 15;
  // Fraction of the window that must hold valid disparities for a normal.
  double normal_min_valid_fraction = 0.5;

  // --- Per-frame ground plane ---
  PlaneFitSpace plane_space = PlaneFitSpace::kDisparity;
  // First estimate of the plane; kSparse needs plane_photometric_refinement and
  // plane_space kDisparity (otherwise the SGBM seed is used). results/vo_speed.md has the n_k
  // errors of both.
  PlaneSeed plane_seed = PlaneSeed::kSparse;
  // Sparse seed: grid step (full-resolution pixels), ZNCC window half size, and the lowest
  // ZNCC score a match may have. The RANSAC threshold and max_rms_px of the sparse fit are
  // those below times plane_downsample (the same disparity error in full-resolution pixels).
  int plane_seed_stride = 16;
  int plane_seed_radius = 3;
  double plane_seed_min_score = 0.8;
  // The plane is fitted on a pair downsampled by this factor (1 = full resolution): n_k is
  // needed for every frame, full-resolution depth only at keyframes.
  int plane_downsample = 2;
  // Sub-pixel refinement iterations of the downsampled disparity (-1 = subpixel_iterations).
  // With the photometric refinement below, which aligns the full-resolution pair directly,
  // the plane hardly needs them: 0 saves ~4 ms CPU per frame, and a frame whose photometric
  // step is rejected falls back to the refined disparity (results/vo_speed.md has
  // the n_k errors of both settings). Default -1 keeps the measured results of this session.
  int plane_subpixel_iterations = -1;
  // Pixel stride when collecting plane samples (after downsampling).
  int plane_sample_stride = 2;
  // RANSAC iterations (at most) and inlier threshold (disparity pixels of the matched,
  // possibly downsampled, pair for kDisparity: SGBM's error in pixels hardly depends on the
  // scale; metres for kMetric).
  int ransac_iterations = 200;
  double ransac_threshold = 0.5;
  // RANSAC stops once the best plane so far would have been sampled from inliers alone with
  // this probability (the usual N = log(1 - p) / log(1 - w^3) for an inlier ratio w; 1 =
  // always ransac_iterations, the default that keeps this session's measured results). A road
  // frame has w > 0.9, so 0.999999 needs ~15 draws instead of 200 (~5 ms CPU per frame less;
  // n_k errors in results/vo_speed.md); the least-squares refit on the inliers, not
  // the draw, sets the plane.
  double ransac_confidence = 1.0;
  // Seed of the RANSAC sampler (results are deterministic for a given seed).
  int ransac_seed = 7;
  // Refine the fitted plane by direct photometric alignment of the full-resolution pair
  // through the plane-induced disparity (Gauss-Newton on the three plane coefficients).
  // Removes the SGBM sub-pixel bias that limits the normal at small disparities.
  bool plane_photometric_refinement = true;
  int photometric_iterations = 10;
  // After the photometric refinement, cells of plane_off_plane_cell_px pixels whose own
  // alignment puts them off the plane by more than plane_off_plane_max_sigma times the
  // robust spread of all cells' offsets (z-scores of a one-parameter disparity shift) are
  // dropped and the plane is refined again on the rest (0 = off). What it removes is what
  // a road's footprint holds besides the carriageway at 4–7 m: kerbs, verges, shoulders that
  // fall away, within the seed's 1 px threshold there but tilting n_k by tenths of a degree
  // (results/normal_test.md, session 21). The cell size trades the offset's noise (∝ 1/size)
  // against how closely the dropped region follows the kerb line: 64 px gave lower n_k errors
  // than 32 or 128 on all three planar twins compared (3, 4 and 5.5 m).
  int plane_off_plane_cell_px = 64;
  double plane_off_plane_max_sigma = 3.0;
  // Validity: frames outside these bounds get valid = false with the reason.
  double min_valid_ratio = 0.2;    // valid disparity pixels / image pixels
  double min_inlier_ratio = 0.7;   // plane inliers / valid samples
  // RMS disparity residual of the inliers (pixels of the matched pair). In disparity rather
  // than metres because
  // depth noise grows with Z^2 while disparity noise does not; rms_m is reported beside it.
  double max_rms_px = 0.35;

  // Throws std::invalid_argument naming the field.
  void Check() const;

  // The disparity search range for a rig (explicit, or from the depth range).
  void DisparityRange(const StereoRig& rig, int* min_disparity_px, int* num_disparities_px) const;
};

nlohmann::ordered_json StereoOptionsToJson(const StereoOptions& options);
// Unknown keys are InputErrors naming `context` (e.g. "cfg.json: section 'stereo'") and the key.
void StereoOptionsFromJson(const nlohmann::json& json, const std::string& context,
                           StereoOptions* options);

}  // namespace pavemap
