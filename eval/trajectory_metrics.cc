#include "eval/trajectory_metrics.h"

#include <glog/logging.h>

#include <cmath>

#include "core/error.h"

namespace pavemap {
namespace {

// Tolerance on time intervals: GPS times such as 0.1·k are not exact in binary.
constexpr double kTimeToleranceS = 1e-9;

double Horizontal(const Eigen::Vector3d& v) { return v.head<2>().norm(); }

// Per segment [begin, end) of the sample indices.
std::vector<std::pair<int, int>> SegmentRanges(const std::vector<int>& segments) {
  std::vector<std::pair<int, int>> ranges;
  const int n = static_cast<int>(segments.size());
  int begin = 0;
  for (int k = 1; k <= n; ++k) {
    if (k == n || segments[k] != segments[begin]) {
      ranges.emplace_back(begin, k);
      begin = k;
    }
  }
  return ranges;
}

struct Prepared {
  Association association;
  std::vector<Rigid3d> antenna_poses;  // world_from_cam · Translation(lever arm)
  std::vector<Eigen::Vector3d> antenna_positions;
  std::vector<Eigen::Vector3d> reference_positions;
  std::vector<int> alignment_indices;
};

Prepared Prepare(const std::vector<StampedPose>& estimate, const std::string& source,
                 const ReferenceTrajectory& reference, const EvalOptions& options) {
  options.Check();
  Prepared p;
  p.association = AssociateTrajectories(estimate, source, reference.poses, reference.source,
                                        options.max_gap_s, options.time_offset_s);
  const Rigid3d cam_from_antenna(Eigen::Quaterniond::Identity(), options.lever_arm_m);
  const auto& samples = p.association.samples;
  const double first_time = samples.front().timestamp_s;
  for (size_t k = 0; k < samples.size(); ++k) {
    p.antenna_poses.push_back(samples[k].estimate * cam_from_antenna);
    p.antenna_positions.push_back(p.antenna_poses.back().translation);
    p.reference_positions.push_back(samples[k].reference.translation);
    if (options.align_first_s <= 0.0 ||
        samples[k].timestamp_s <= first_time + options.align_first_s + kTimeToleranceS) {
      p.alignment_indices.push_back(static_cast<int>(k));
    }
  }
  return p;
}

PointAlignment Fit(const Prepared& p, const std::string& source, const EvalOptions& options) {
  std::vector<Eigen::Vector3d> from;
  std::vector<Eigen::Vector3d> to;
  for (int k : p.alignment_indices) {
    from.push_back(p.antenna_positions[k]);
    to.push_back(p.reference_positions[k]);
  }
  PointAlignment fit = AlignPoints(from, to, options.alignment, source);
  if (options.alignment != AlignmentType::kNone && fit.spread_ratio < 1e-2) {
    LOG(WARNING) << source << ": the " << fit.num_points << " alignment samples are nearly "
                 << "collinear (spread ratio " << fit.spread_ratio << "): the rotation about "
                 << "the track (roll) is poorly determined; AlignPointsWithKnownUp fixes it "
                 << "when the up direction is known";
  }
  return fit;
}

}  // namespace

std::vector<std::pair<int, int>> SelectRdePairs(const std::vector<Eigen::Vector3d>& reference,
                                                const std::vector<double>& timestamps_s,
                                                const std::vector<int>& segments, double delta,
                                                DeltaUnit unit) {
  std::vector<std::pair<int, int>> pairs;
  for (const auto& [begin, end] : SegmentRanges(segments)) {
    if (unit == DeltaUnit::kSamples) {
      const int step = static_cast<int>(std::lround(delta));
      for (int i = begin; i + step < end; ++i) pairs.emplace_back(i, i + step);
      continue;
    }
    // Cumulative reference path (or time) from the segment start; j(i) never decreases.
    std::vector<double> along(end - begin, 0.0);
    for (int k = begin + 1; k < end; ++k) {
      along[k - begin] = unit == DeltaUnit::kMeters
                             ? along[k - 1 - begin] + (reference[k] - reference[k - 1]).norm()
                             : timestamps_s[k] - timestamps_s[begin];
    }
    const double tolerance = unit == DeltaUnit::kSeconds ? kTimeToleranceS : 0.0;
    int j = begin + 1;
    for (int i = begin; i < end; ++i) {
      if (j <= i) j = i + 1;
      while (j < end && along[j - begin] - along[i - begin] < delta - tolerance) ++j;
      if (j >= end) break;
      pairs.emplace_back(i, j);
    }
  }
  return pairs;
}

std::vector<std::pair<int, int>> SelectRpePairs(const std::vector<Eigen::Vector3d>& path_positions,
                                                const std::vector<double>& timestamps_s,
                                                const std::vector<int>& segments, double delta,
                                                DeltaUnit unit) {
  std::vector<std::pair<int, int>> pairs;
  for (const auto& [begin, end] : SegmentRanges(segments)) {
    std::vector<int> ids;
    if (unit == DeltaUnit::kSamples) {
      const int step = static_cast<int>(std::lround(delta));
      for (int k = begin; k < end; k += step) ids.push_back(k);
    } else {
      // evo's filter_pairs_by_path: the accumulator starts at the segment's first pose, and an
      // index is taken (and the accumulator reset) when it reaches Δ.
      const double tolerance = unit == DeltaUnit::kSeconds ? kTimeToleranceS : 0.0;
      double walked = 0.0;
      for (int k = begin; k < end; ++k) {
        if (k > begin) {
          walked += unit == DeltaUnit::kMeters
                        ? (path_positions[k] - path_positions[k - 1]).norm()
                        : timestamps_s[k] - timestamps_s[k - 1];
        }
        if (walked >= delta - tolerance) {
          ids.push_back(k);
          walked = 0.0;
        }
      }
    }
    for (size_t m = 1; m < ids.size(); ++m) pairs.emplace_back(ids[m - 1], ids[m]);
  }
  return pairs;
}

PointAlignment AlignTrajectoryToReference(const std::vector<StampedPose>& world_from_cam,
                                          const ReferenceTrajectory& reference,
                                          const EvalOptions& options) {
  const Prepared p = Prepare(world_from_cam, "trajectory", reference, options);
  return Fit(p, "trajectory vs " + reference.source, options);
}

EstimateEvaluation EvaluateEstimate(const std::vector<StampedPose>& estimate,
                                    const std::string& name, const std::string& source,
                                    const ReferenceTrajectory& reference,
                                    const EvalOptions& options) {
  const Prepared p = Prepare(estimate, source, reference, options);
  EstimateEvaluation e;
  e.name = name;
  e.source = source;
  e.num_estimate_poses = static_cast<int>(estimate.size());
  e.num_reference = p.association.num_reference;
  e.num_used = static_cast<int>(p.association.samples.size());
  e.num_outside = p.association.num_outside;
  e.num_in_gaps = p.association.num_in_gaps;
  e.num_gaps = p.association.num_gaps;
  e.num_segments = p.association.num_segments;
  e.alignment = options.alignment;
  e.fit = Fit(p, source + " vs " + reference.source, options);
  const Sim3d& s = e.fit.target_from_source;

  const int n = e.num_used;
  e.timestamps_s.reserve(n);
  e.segments.reserve(n);
  e.estimate_aligned.reserve(n);
  e.ate_horizontal_m.reserve(n);
  e.ate_3d_m.reserve(n);
  e.ate_vertical_m.reserve(n);
  for (int k = 0; k < n; ++k) {
    const AssociatedSample& sample = p.association.samples[k];
    const Eigen::Vector3d aligned = s * p.antenna_positions[k];
    const Eigen::Vector3d difference = aligned - p.reference_positions[k];
    e.timestamps_s.push_back(sample.timestamp_s);
    e.segments.push_back(sample.segment);
    e.estimate_aligned.push_back(aligned);
    e.ate_horizontal_m.push_back(Horizontal(difference));
    e.ate_3d_m.push_back(difference.norm());
    e.ate_vertical_m.push_back(std::abs(difference.z()));
  }
  e.reference_positions = p.reference_positions;
  e.ate_horizontal = ComputeStatistics(e.ate_horizontal_m);
  e.ate_3d = ComputeStatistics(e.ate_3d_m);
  e.ate_vertical = ComputeStatistics(e.ate_vertical_m);

  std::vector<double> errors;
  for (const auto& [i, j] : SelectRdePairs(e.reference_positions, e.timestamps_s, e.segments,
                                           options.rde_delta, options.rde_delta_unit)) {
    RdePair pair;
    pair.i = i;
    pair.j = j;
    pair.estimate_distance_m = Horizontal(e.estimate_aligned[j] - e.estimate_aligned[i]);
    pair.reference_distance_m = Horizontal(e.reference_positions[j] - e.reference_positions[i]);
    pair.error_m = std::abs(pair.estimate_distance_m - pair.reference_distance_m);
    e.rde.push_back(pair);
    errors.push_back(pair.error_m);
  }
  e.rde_stats = ComputeStatistics(errors);

  e.has_rpe = reference.has_orientation;
  if (e.has_rpe) {
    std::vector<Rigid3d> estimate_poses;
    estimate_poses.reserve(n);
    for (int k = 0; k < n; ++k) estimate_poses.push_back(s.TransformPose(p.antenna_poses[k]));
    const std::vector<Eigen::Vector3d>& path =
        options.rpe_pairs_from == PairsFrom::kEstimate ? e.estimate_aligned
                                                       : e.reference_positions;
    std::vector<double> translations;
    std::vector<double> rotations;
    for (const auto& [i, j] : SelectRpePairs(path, e.timestamps_s, e.segments,
                                             options.rpe_delta, options.rpe_delta_unit)) {
      const Rigid3d& q_i = p.association.samples[i].reference;
      const Rigid3d& q_j = p.association.samples[j].reference;
      const Rigid3d reference_relative = q_i.Inverse() * q_j;
      const Rigid3d estimate_relative = estimate_poses[i].Inverse() * estimate_poses[j];
      const Rigid3d error = reference_relative.Inverse() * estimate_relative;
      RpePair pair;
      pair.i = i;
      pair.j = j;
      pair.translation_m = error.translation.norm();
      pair.rotation_deg = RotationAngleBetween(Eigen::Quaterniond::Identity(), error.rotation) *
                          180.0 / M_PI;
      e.rpe.push_back(pair);
      translations.push_back(pair.translation_m);
      rotations.push_back(pair.rotation_deg);
    }
    e.rpe_translation = ComputeStatistics(translations);
    e.rpe_rotation_deg = ComputeStatistics(rotations);
  }
  return e;
}

}  // namespace pavemap
