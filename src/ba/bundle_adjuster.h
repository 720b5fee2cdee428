#pragma once

// The full normal-constrained bundle adjustment (paper Eq. 8) over the keyframes of a
// SparseMap, followed by the re-estimation of every other frame against the optimised map:
//
//   BundleAdjuster adjuster(options);                         // how to solve
//   BaProblemConfig config = BaProblemConfig::AllKeyframes(map);  // what is free
//   BaSummary summary = adjuster.Solve(config, &map);
//
// Steps: (1) solve with robust reprojection residuals (stereo 3-D, mono 2-D, weighted by the
// pyramid level) and λ·ρ(|e_k|²) normal residuals, n_w on the unit sphere; (2) measure the
// residuals' pixel σ (BaOptions::measure_pixel_sigma) and χ² test every observation at
// 7.815 (stereo) / 5.991 (mono) in units of 2σ, rejected observations leave the map; (3)
// solve again without them, the losses in that unit and the normal terms at λσ²; (4) landmarks seen by too few keyframes to be in the problem
// follow their keyframe's correction; (5) each non-keyframe gets the interpolated correction
// of its neighbouring keyframes, then a pose-only optimisation against the optimised
// landmarks with its own normal factor (n_w constant) and χ² rejection.
// Deterministic: the same map and options give bit-identical results for any num_threads.

#include <nlohmann/json_fwd.hpp>

#include <Eigen/Core>
#include <cstdint>
#include <functional>
#include <set>
#include <string>
#include <vector>

#include "ba/ba_options.h"
#include "ba/normal_consistency.h"
#include "ba/sparse_map.h"

namespace pavemap {

// What is free in a BA problem (COLMAP's BundleAdjustmentConfig pattern).
class BaProblemConfig {
 public:
  // Every keyframe of the map; normal terms on the keyframes with a valid ground normal;
  // n_w free; the gauge fixed automatically.
  static BaProblemConfig AllKeyframes(const SparseMap& map);

  // Frames (ids into SparseMap::frames) whose poses are in the problem.
  void AddFrame(int frame_id) { frames_.insert(frame_id); }
  bool HasFrame(int frame_id) const { return frames_.count(frame_id) > 0; }
  const std::set<int>& frames() const { return frames_; }

  // Poses held constant (they still constrain the landmarks they see).
  void SetConstantPose(int frame_id) { constant_frames_.insert(frame_id); }
  bool IsConstantPose(int frame_id) const { return constant_frames_.count(frame_id) > 0; }
  const std::set<int>& constant_frames() const { return constant_frames_; }

  // When on (default), the first frame of every group of frames connected through shared
  // landmarks is held constant unless the group already has a constant frame: the first
  // keyframe fixes the gauge, and a map re-initialised after a tracking loss keeps the
  // VO's placement of its new segment instead of floating freely.
  void SetAutomaticGauge(bool on) { automatic_gauge_ = on; }
  bool automatic_gauge() const { return automatic_gauge_; }

  // Frames whose ground-normal residual is in the problem (only used when λ > 0 and the
  // frame's ground normal is valid).
  void AddNormalTerm(int frame_id) { normal_frames_.insert(frame_id); }
  void RemoveNormalTerm(int frame_id) { normal_frames_.erase(frame_id); }
  bool HasNormalTerm(int frame_id) const { return normal_frames_.count(frame_id) > 0; }

  // Whether n_w is optimised (on the unit sphere) or held at the map's value.
  void SetNormalInWorldFree(bool free) { normal_in_world_free_ = free; }
  bool normal_in_world_free() const { return normal_in_world_free_; }

 private:
  std::set<int> frames_;
  std::set<int> constant_frames_;
  std::set<int> normal_frames_;
  bool automatic_gauge_ = true;
  bool normal_in_world_free_ = true;
};

// One Ceres solve.
struct BaSolveSummary {
  double initial_cost = 0.0;
  double final_cost = 0.0;
  int num_iterations = 0;
  double time_s = 0.0;
  std::string termination;  // Ceres' termination type, e.g. "CONVERGENCE"
  bool usable = false;      // Ceres' IsSolutionUsable()
  // Block sizes "row,e,f" of the Schur eliminator Ceres used ("d" = dynamic; see
  // schur_ordering.h for why this should read 3,3,3). Segments that differ: "mixed".
  std::string schur_structure;
};

struct BaSummary {
  // The problem.
  int num_keyframes = 0;           // poses in the problem
  int num_constant_keyframes = 0;  // held constant (gauge and user-fixed)
  int num_landmarks = 0;           // landmarks in the first solve
  int num_stereo_residuals = 0;    // in the first solve
  int num_mono_residuals = 0;
  int num_normal_residuals = 0;
  std::string linear_solver;  // the Ceres solver actually used
  int ceres_threads = 1;
  // Keyframe problems solved: 1, or the segments of a long flight (BaOptions::
  // segment_min_keyframes; costs, iterations and times below are then sums over them).
  int num_segments = 1;

  // The two solves (second_solve.num_iterations == 0 when nothing was rejected).
  BaSolveSummary first_solve;
  BaSolveSummary second_solve;
  double initial_cost = 0.0;  // first_solve.initial_cost
  double final_cost = 0.0;    // of the last solve
  int num_iterations = 0;     // both solves

  // σ of a whitened reprojection residual component measured after the first solve
  // (BaOptions::measure_pixel_sigma; 0 when not measured; segmented: the median of the
  // segments'), and the unit σ the χ² tests, second solves and frame re-estimation used
  // (measured_sigma_factor times it, or BaOptions::pixel_sigma).
  double pixel_sigma_measured = 0.0;
  double pixel_sigma_used = 0.0;
  // The normal terms' weight in the second solve and the frame re-estimation: λ
  // (normal_weight_used) times the measured σ² (pixel_sigma² when not measured), the
  // reprojection residuals being whitened for 1 px.
  double normal_weight_in_solve = 0.0;

  // Outliers.
  int num_outliers_removed = 0;        // keyframe observations rejected by the χ² test
  int num_behind_camera_removed = 0;   // observations whose point was behind the camera
  int num_landmarks_invalidated = 0;   // landmarks left without any observation

  // Global normal.
  Eigen::Vector3d normal_in_world_before = Eigen::Vector3d::Zero();
  Eigen::Vector3d normal_in_world_after = Eigen::Vector3d::Zero();
  double normal_in_world_change_deg = 0.0;
  // λ used (BaOptions::normal_weight, or estimated with NormalWeightMode::kAuto) and the
  // estimate's robust σ of one residual component and autocorrelation time (keyframes).
  double normal_weight_used = 0.0;
  double normal_sigma_deg = 0.0;
  double normal_tau = 0.0;
  // BaOptions::normal_test (run by RunBa): whether it ran, its result, the time of the
  // image-only BA and the test, and whether the normal factor was used in the end.
  bool normal_test_ran = false;
  NormalConsistency normal_test;
  double normal_test_time_s = 0.0;
  bool normal_factor_used = false;

  // Re-estimation of the other frames.
  int num_frames_refined = 0;       // pose-only optimised
  int num_frames_interpolated = 0;  // too few observations: interpolated correction only
  int num_frame_outliers_removed = 0;
  double frames_time_s = 0.0;
  // Frames whose ground the VO left unmeasured (FrameGroundNormal::measured) that RunBa
  // measured for the normal factor, their time, and those left without (no measurer).
  int num_grounds_measured = 0;
  double grounds_time_s = 0.0;
  int num_grounds_missing = 0;

  double total_time_s = 0.0;

  // Both solves returned a usable solution (an empty problem counts as usable).
  bool IsSolutionUsable() const;
};

nlohmann::ordered_json BaSummaryToJson(const BaSummary& summary);

// Streams a map's observations in the map's order, a chunk at a time, for maps whose
// observations are too many to hold (see BundleAdjuster::Solve with a source, and RunBa).
class ObservationSource {
 public:
  virtual ~ObservationSource() = default;
  // Replaces *observations with the next chunk; false, with it empty, at the end.
  virtual bool Next(std::vector<StereoObservation>* observations) = 0;
};

class BundleAdjuster {
 public:
  // Throws std::invalid_argument (from BaOptions::Check) for invalid options.
  explicit BundleAdjuster(const BaOptions& options);

  // Optimises `map` in place: keyframe poses, landmarks, n_w (if free), then the other
  // frames. Throws std::invalid_argument when the config names frames outside the map.
  // `before_other_frames` (optional) is called once, after the keyframe solves and before
  // the other frames are re-estimated; until then nothing reads those frames' grounds, so
  // another thread may be measuring them (RunBa).
  BaSummary Solve(const BaProblemConfig& config, SparseMap* map,
                  const std::function<void()>& before_other_frames = nullptr) const;

  // The same with the observations streamed, so that memory holds only the problem frames'
  // observations, never the other frames' (most of a flight's): `map->observations` must be
  // exactly the problem frames' observations, in `source`'s order; `source` streams every
  // observation of the map in an order whose frame ids never decrease (as the VO writes
  // map.bin), and is read once, after the keyframe solves. `*rejected` gets one flag per
  // streamed observation (1: removed from the map). map->observations ends as in Solve (the
  // problem frames' surviving observations); landmarks, poses, n_w and the summary are
  // bit-identical to Solve on the whole map. Throws std::invalid_argument when the source
  // breaks that contract.
  BaSummary Solve(const BaProblemConfig& config, SparseMap* map, ObservationSource* source,
                  std::vector<char>* rejected,
                  const std::function<void()>& before_other_frames = nullptr) const;

  const BaOptions& options() const { return options_; }

 private:
  BaOptions options_;
};

}  // namespace pavemap
