#pragma once

// How a trajectory is scored against a reference (GPS or ground-truth poses). One struct,
// one JSON section ("evaluation" in the pipeline config), shared by `pavemap evaluate` and
// the evaluation step of `pavemap reconstruct`. Definitions: docs/evaluation.md.

#include <Eigen/Core>
#include <nlohmann/json_fwd.hpp>
#include <string>
#include <vector>

namespace pavemap {

// The transform S fitted (Umeyama) from the estimate onto the reference before ATE.
enum class AlignmentType {
  kSe3,   // rotation + translation (the paper's choice; metric stereo VO has no scale drift)
  kSim3,  // plus one scale (monocular methods)
  kNone,  // the estimate is already in the reference frame
};
const char* ToString(AlignmentType type);
// Accepts "se3", "sim3", "none"; InputError naming `context` otherwise.
AlignmentType ParseAlignmentType(const std::string& name, const std::string& context);

// Unit of an interval Δ between the two samples of an RDE or RPE pair.
enum class DeltaUnit {
  kSamples,  // associated samples (after dropping the ones in estimate gaps)
  kMeters,   // path length
  kSeconds,  // reference time
};
const char* ToString(DeltaUnit unit);
// Accepts "samples", "m", "s".
DeltaUnit ParseDeltaUnit(const std::string& name, const std::string& context);

// Whose path length selects the RPE pairs when rpe_delta_unit is metres. evo (evo_rpe
// --delta_unit m) walks the ESTIMATE's path by default; "reference" is the variant many papers
// describe (evo's --pairs_from_reference).
enum class PairsFrom { kEstimate, kReference };
const char* ToString(PairsFrom from);
PairsFrom ParsePairsFrom(const std::string& name, const std::string& context);

struct EvalOptions {
  // Fitted transform from the estimate onto the reference: se3, sim3 or none.
  AlignmentType alignment = AlignmentType::kSe3;
  // Fit the alignment on the associated samples of the first N seconds only; 0 = all samples.
  double align_first_s = 0.0;
  // A reference sample is scored only when the two estimate poses bracketing it are at most
  // this far apart in time (so both are within max_gap_s of it); longer estimate gaps
  // (tracking loss) are never interpolated across. A pose exactly at the sample always counts.
  double max_gap_s = 0.25;
  // Added to every estimate timestamp before association (estimate clock + offset =
  // reference clock), seconds.
  double time_offset_s = 0.0;
  // RDE interval Δ (paper: 20 GPS samples) and its unit. Pairs are (i, i+Δ) for every i,
  // never spanning an estimate gap; in metres and seconds j is the first sample at least Δ
  // of reference path / time after i.
  double rde_delta = 20.0;
  DeltaUnit rde_delta_unit = DeltaUnit::kSamples;
  // Standard RPE (TUM/evo definition, consecutive pairs as evo_rpe does), needs reference
  // orientations (ground-truth poses, not GPS). Δ and its unit.
  double rpe_delta = 10.0;
  DeltaUnit rpe_delta_unit = DeltaUnit::kMeters;
  // Whose path selects RPE pairs in metres (evo default: estimate).
  PairsFrom rpe_pairs_from = PairsFrom::kEstimate;
  // GPS antenna position in the left-camera frame, metres: the estimate's antenna position
  // world_from_cam * lever_arm is compared with the GPS (applied before alignment).
  Eigen::Vector3d lever_arm_m = Eigen::Vector3d::Zero();
  // ENU origin for gps.csv as [latitude_deg, longitude_deg, altitude_m]; empty = first fix.
  std::vector<double> enu_origin;

  // std::invalid_argument naming the field.
  void Check() const;
};

nlohmann::ordered_json EvalOptionsToJson(const EvalOptions& options);
// Strict: unknown keys and wrong types are InputErrors naming `context` and the key; the
// result is Check()ed (InputError).
void EvalOptionsFromJson(const nlohmann::json& json, const std::string& context,
                         EvalOptions* options);

}  // namespace pavemap
