#pragma once

// Scoring one estimate against one reference: association, alignment, ATE, RDE, RPE.
// Definitions (paper §IV-C and DESIGN.md "Evaluation"): docs/evaluation.md.

#include <Eigen/Core>
#include <string>
#include <vector>

#include "core/rigid3d.h"
#include "eval/alignment.h"
#include "eval/association.h"
#include "eval/eval_options.h"
#include "eval/reference.h"
#include "eval/statistics.h"

namespace pavemap {

// A pair of associated samples (indices into EstimateEvaluation's per-sample vectors).
struct RdePair {
  int i = 0;
  int j = 0;
  double estimate_distance_m = 0.0;   // |Π(S·p_j − S·p_i)|
  double reference_distance_m = 0.0;  // |Π(g_j − g_i)|
  double error_m = 0.0;               // |difference|
};

struct RpePair {
  int i = 0;
  int j = 0;
  double translation_m = 0.0;  // |t(E)|, E = (Q_i⁻¹Q_j)⁻¹ (P_i⁻¹P_j)
  double rotation_deg = 0.0;   // angle of R(E)
};

struct EstimateEvaluation {
  std::string name;    // column group of the tables, e.g. "ours"
  std::string source;  // file (or "in-memory")

  // Association counts.
  int num_estimate_poses = 0;
  int num_reference = 0;
  int num_used = 0;
  int num_outside = 0;
  int num_in_gaps = 0;
  int num_gaps = 0;
  int num_segments = 0;

  // reference_from_estimate S (for the pipeline: enu_from_world).
  AlignmentType alignment = AlignmentType::kSe3;
  PointAlignment fit;

  // Per associated sample.
  std::vector<double> timestamps_s;
  std::vector<int> segments;
  std::vector<Eigen::Vector3d> estimate_aligned;  // S·(world_from_cam · lever arm)
  std::vector<Eigen::Vector3d> reference_positions;
  std::vector<double> ate_horizontal_m;  // |Π(S·p − g)| (x, y)
  std::vector<double> ate_3d_m;          // |S·p − g|
  std::vector<double> ate_vertical_m;    // |z(S·p − g)|
  std::vector<RdePair> rde;
  std::vector<RpePair> rpe;  // empty when the reference has no orientation

  ErrorStatistics ate_horizontal;
  ErrorStatistics ate_3d;
  ErrorStatistics ate_vertical;
  ErrorStatistics rde_stats;
  bool has_rpe = false;
  ErrorStatistics rpe_translation;
  ErrorStatistics rpe_rotation_deg;
};

// The full evaluation of `estimate` (world_from_cam poses) against `reference`. Throws
// InputError for bad input (see AssociateTrajectories, AlignPoints), naming `source`.
EstimateEvaluation EvaluateEstimate(const std::vector<StampedPose>& estimate,
                                    const std::string& name, const std::string& source,
                                    const ReferenceTrajectory& reference,
                                    const EvalOptions& options);

// The alignment alone, for the pipeline to georeference its map: S = enu_from_world fitted on
// the associated samples of `world_from_cam` (lever arm applied) against `reference` exactly
// as EvaluateEstimate does. For SE(3) alignments, S.ToRigid3d() is the Rigid3d.
PointAlignment AlignTrajectoryToReference(const std::vector<StampedPose>& world_from_cam,
                                          const ReferenceTrajectory& reference,
                                          const EvalOptions& options);

// Pair selection, exposed for tests. Positions/times are those of the associated samples;
// `segments` as in AssociatedSample. RDE: sliding pairs (i, j(i)) for every i.
std::vector<std::pair<int, int>> SelectRdePairs(const std::vector<Eigen::Vector3d>& reference,
                                                const std::vector<double>& timestamps_s,
                                                const std::vector<int>& segments, double delta,
                                                DeltaUnit unit);
// RPE: consecutive pairs as evo_rpe selects them (samples: 0, Δ, 2Δ…; metres: the indices
// where the path walked since the previous index first reaches Δ; seconds: likewise in time),
// restarted in every segment. `path_positions` is the trajectory whose path length counts.
std::vector<std::pair<int, int>> SelectRpePairs(const std::vector<Eigen::Vector3d>& path_positions,
                                                const std::vector<double>& timestamps_s,
                                                const std::vector<int>& segments, double delta,
                                                DeltaUnit unit);

}  // namespace pavemap
