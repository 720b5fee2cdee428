#pragma once

#include <string>
#include <vector>

#include "core/rigid3d.h"

namespace pavemap {

// One reference sample with the estimate interpolated at its time.
struct AssociatedSample {
  double timestamp_s = 0.0;  // reference clock
  int reference_index = 0;   // index into the reference trajectory
  Rigid3d estimate;          // estimate pose at timestamp_s (SE(3) interpolation)
  Rigid3d reference;         // reference pose (GPS: identity rotation)
  // Runs of consecutive reference samples without a dropped one in between share a segment;
  // RDE/RPE pairs never span two segments, so an estimate gap is never bridged.
  int segment = 0;
};

struct Association {
  std::vector<AssociatedSample> samples;
  int num_reference = 0;
  // Reference samples before the estimate's first or after its last pose.
  int num_outside = 0;
  // Reference samples inside an estimate gap longer than max_gap_s.
  int num_in_gaps = 0;
  // Number of estimate gaps longer than max_gap_s inside the overlap.
  int num_gaps = 0;
  int num_segments = 0;
};

// Interpolates `estimate` (times shifted by time_offset_s) at every reference time where it is
// defined: an estimate pose exactly at the time (within 1 ns), or two bracketing poses at most
// max_gap_s apart (slerp + linear, core's Interpolate). Throws InputError naming the sources
// for empty or non-finite input, times that do not increase strictly, and when no reference
// sample could be associated (no time overlap, with both time ranges in the message).
Association AssociateTrajectories(const std::vector<StampedPose>& estimate,
                                  const std::string& estimate_source,
                                  const std::vector<StampedPose>& reference,
                                  const std::string& reference_source, double max_gap_s,
                                  double time_offset_s);

// Checks times (finite, strictly increasing) and poses (finite); InputError naming `source`
// and the 1-based pose index otherwise.
void ValidateTrajectory(const std::vector<StampedPose>& poses, const std::string& source);

}  // namespace pavemap
