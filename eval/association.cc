#include "eval/association.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "core/error.h"

namespace pavemap {
namespace {

constexpr double kSameTimeS = 1e-9;

std::string FormatTime(double t) {
  char text[64];
  std::snprintf(text, sizeof(text), "%.6f", t);
  return text;
}

}  // namespace

void ValidateTrajectory(const std::vector<StampedPose>& poses, const std::string& source) {
  if (poses.empty()) ThrowInputError(source, "trajectory is empty");
  for (size_t i = 0; i < poses.size(); ++i) {
    const StampedPose& p = poses[i];
    if (!std::isfinite(p.timestamp_s) || !p.pose.translation.allFinite() ||
        !p.pose.rotation.coeffs().allFinite()) {
      ThrowInputError(source, "pose " + std::to_string(i + 1) +
                                  " has a non-finite (NaN or infinite) time or value");
    }
    if (i > 0 && p.timestamp_s <= poses[i - 1].timestamp_s) {
      ThrowInputError(source, "pose " + std::to_string(i + 1) + ": timestamps must increase "
                              "strictly (got " + FormatTime(p.timestamp_s) + " after " +
                              FormatTime(poses[i - 1].timestamp_s) + ")");
    }
  }
}

Association AssociateTrajectories(const std::vector<StampedPose>& estimate,
                                  const std::string& estimate_source,
                                  const std::vector<StampedPose>& reference,
                                  const std::string& reference_source, double max_gap_s,
                                  double time_offset_s) {
  ValidateTrajectory(estimate, estimate_source);
  ValidateTrajectory(reference, reference_source);
  Association association;
  association.num_reference = static_cast<int>(reference.size());
  association.samples.reserve(reference.size());

  const size_t n = estimate.size();
  auto estimate_time = [&](size_t k) { return estimate[k].timestamp_s + time_offset_s; };
  // Estimate gaps inside the reference's time range, counted once each.
  for (size_t k = 1; k < n; ++k) {
    if (estimate_time(k) - estimate_time(k - 1) > max_gap_s &&
        estimate_time(k) > reference.front().timestamp_s &&
        estimate_time(k - 1) < reference.back().timestamp_s) {
      ++association.num_gaps;
    }
  }

  // Both sequences are sorted: one forward sweep, O(n + m).
  size_t k = 0;  // first estimate pose with time >= t - kSameTimeS
  int segment = 0;
  bool dropped_since_last = false;
  for (size_t r = 0; r < reference.size(); ++r) {
    const double t = reference[r].timestamp_s;
    while (k < n && estimate_time(k) < t - kSameTimeS) ++k;
    bool ok = false;
    Rigid3d pose;
    if (k < n && std::abs(estimate_time(k) - t) <= kSameTimeS) {
      pose = estimate[k].pose;
      ok = true;
    } else if (k == 0 || k == n) {
      ++association.num_outside;
    } else {
      const double t0 = estimate_time(k - 1);
      const double t1 = estimate_time(k);
      if (t1 - t0 <= max_gap_s) {
        pose = Interpolate(estimate[k - 1].pose, estimate[k].pose, (t - t0) / (t1 - t0));
        ok = true;
      } else {
        ++association.num_in_gaps;
      }
    }
    if (!ok) {
      dropped_since_last = true;
      continue;
    }
    if (dropped_since_last && !association.samples.empty()) ++segment;
    dropped_since_last = false;
    AssociatedSample sample;
    sample.timestamp_s = t;
    sample.reference_index = static_cast<int>(r);
    sample.estimate = pose;
    sample.reference = reference[r].pose;
    sample.segment = segment;
    association.samples.push_back(sample);
  }
  if (association.samples.empty()) {
    throw InputError(
        "no time overlap between estimate " + estimate_source + " (" +
        FormatTime(estimate_time(0)) + " .. " + FormatTime(estimate_time(n - 1)) +
        " s after a time offset of " + FormatTime(time_offset_s) + " s) and reference " +
        reference_source + " (" + FormatTime(reference.front().timestamp_s) + " .. " +
        FormatTime(reference.back().timestamp_s) + " s) within max_gap_s = " +
        FormatTime(max_gap_s) + " s: check the clocks, evaluation.time_offset_s and max_gap_s");
  }
  association.num_segments = segment + 1;
  return association;
}

}  // namespace pavemap
