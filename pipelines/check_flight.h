#pragma once

// `pavemap check FLIGHT`: everything the reader validates, without reconstructing, so that a
// bad flight is found in seconds instead of after an hour of processing.

#include <string>
#include <vector>

#include "core/error.h"
#include "core/stereo_rig.h"
#include "io/flight_reader.h"

namespace pavemap {

struct CheckFlightOptions {
  // The flight directory (any supported layout).
  std::string flight_dir;
  // Layout and bad-input policies (the "input" config section).
  FlightReaderOptions input;
  // Decode every frame (slow for long flights: reads all images once); otherwise only the
  // checks done on open (first readable frame; under strict, that every image exists).
  bool all_frames = true;
  // Frame clock + this = GPS clock (the evaluation's `time_offset_s`), for the GPS checks.
  double gps_time_offset_s = 0.0;

  // Throws InputError when flight_dir is empty.
  void Check() const;
};

struct CheckFlightSummary {
  FlightLayout layout = FlightLayout::kAuto;
  StereoRig rig;  // the rectified rig the stages will use
  bool rectified_by_reader = false;
  int num_frames = 0;
  int num_frames_checked = 0;
  int num_frames_readable = 0;
  double first_timestamp_s = 0.0;
  double last_timestamp_s = 0.0;
  // Frame timing: the median interval, and the intervals over 2.5 of it (two or more frames
  // missing: the VO bridges them with its motion model), with the longest and the frame list
  // line after it. Facts about the recording, not problems, so no warnings.
  double median_frame_interval_s = 0.0;
  int num_frame_gaps = 0;
  double longest_frame_gap_s = 0.0;
  int longest_frame_gap_line = 0;
  bool has_gps = false;
  int num_gps_fixes = 0;
  double first_gps_s = 0.0, last_gps_s = 0.0, median_gps_interval_s = 0.0;
  bool has_groundtruth = false;
  int num_groundtruth_poses = 0;  // groundtruth/poses.tum, read as the evaluation reads it
  // Frames and GPS rows dropped under the skip policy, with their lines; then the GPS log's
  // gaps and the ends of the flight it does not cover (geo's ReadFlightGpsCsv).
  std::vector<InputWarning> warnings;
};

// Throws InputError on any problem the strict policy rejects (and on the unrecoverable ones
// under skip: missing calibration, bad frame list, calibration not matching the images).
CheckFlightSummary RunCheckFlight(const CheckFlightOptions& options);

// A few human-readable lines (layout, rig, counts, then one line per warning).
std::string FormatCheckFlightSummary(const CheckFlightSummary& summary);

}  // namespace pavemap
