#include "pipelines/check_flight.h"

#include <cstdio>
#include <vector>

#include "core/median.h"
#include "core/progress.h"
#include "geo/gps_log.h"
#include "io/trajectory_io.h"

namespace pavemap {

void CheckFlightOptions::Check() const {
  if (flight_dir.empty()) throw InputError("check: the flight directory is required");
  input.Check();
}

namespace {

// The intervals between consecutive timestamps.
template <typename Stamped>
std::vector<double> Intervals(const std::vector<Stamped>& items) {
  std::vector<double> intervals;
  for (size_t i = 1; i < items.size(); ++i) {
    intervals.push_back(items[i].timestamp_s - items[i - 1].timestamp_s);
  }
  return intervals;
}

void SummariseFrameTiming(const std::vector<FrameRecord>& frames, CheckFlightSummary* summary) {
  const std::vector<double> intervals = Intervals(frames);
  summary->median_frame_interval_s = Median(intervals);
  for (size_t i = 0; i < intervals.size(); ++i) {
    // Over 2.5 intervals: two or more frames missing, whatever the timing jitter.
    if (intervals[i] <= 2.5 * summary->median_frame_interval_s) continue;
    ++summary->num_frame_gaps;
    if (intervals[i] > summary->longest_frame_gap_s) {
      summary->longest_frame_gap_s = intervals[i];
      summary->longest_frame_gap_line = frames[i + 1].line;
    }
  }
}

}  // namespace

CheckFlightSummary RunCheckFlight(const CheckFlightOptions& options) {
  options.Check();
  FlightReader reader(options.flight_dir, options.input);
  CheckFlightSummary summary;
  summary.layout = reader.layout();
  summary.rig = reader.rig();
  summary.rectified_by_reader = reader.calibration().needs_rectification;
  summary.num_frames = reader.num_frames();
  summary.first_timestamp_s = reader.frames().front().timestamp_s;
  summary.last_timestamp_s = reader.frames().back().timestamp_s;
  SummariseFrameTiming(reader.frames(), &summary);
  // The GPS log and the ground truth first: a log on another clock is found in a second, not
  // after every image has been decoded. Their warnings follow the frames' in the summary.
  std::vector<InputWarning> gps_warnings;
  const std::string gps_path = reader.gps_path();
  if (!gps_path.empty()) {
    summary.has_gps = true;
    const std::vector<GpsFix> fixes =
        ReadFlightGpsCsv(gps_path, options.input.bad_gps_row_policy,
                         summary.first_timestamp_s + options.gps_time_offset_s,
                         summary.last_timestamp_s + options.gps_time_offset_s, &gps_warnings);
    summary.num_gps_fixes = static_cast<int>(fixes.size());
    summary.first_gps_s = fixes.front().timestamp_s;  // ReadFlightGpsCsv rejects an empty log
    summary.last_gps_s = fixes.back().timestamp_s;
    summary.median_gps_interval_s = Median(Intervals(fixes));
  }
  summary.has_groundtruth = !reader.groundtruth_poses_path().empty();
  if (summary.has_groundtruth) {
    // Read as the evaluation reads it, so a malformed file is found here.
    summary.num_groundtruth_poses =
        static_cast<int>(ReadTumTrajectory(reader.groundtruth_poses_path()).size());
  }
  if (options.all_frames) {
    ProgressReporter progress("check: reading frames", reader.num_frames());
    StereoFrame frame;
    for (int i = 0; i < reader.num_frames(); ++i) {
      if (reader.LoadFrame(i, &frame)) ++summary.num_frames_readable;
      ++summary.num_frames_checked;
      progress.Update(i + 1);
    }
    progress.Finish();
  }
  summary.warnings = reader.warnings();
  summary.warnings.insert(summary.warnings.end(), gps_warnings.begin(), gps_warnings.end());
  return summary;
}

std::string FormatCheckFlightSummary(const CheckFlightSummary& summary) {
  const StereoRig& rig = summary.rig;
  char text[512];
  std::snprintf(text, sizeof(text),
                "layout: %s\n"
                "rig: %dx%d fx=%.4f fy=%.4f cx=%.4f cy=%.4f baseline=%.6f m%s\n"
                "frames: %d listed, %.6f s to %.6f s",
                ToString(summary.layout), rig.width, rig.height, rig.fx, rig.fy, rig.cx, rig.cy,
                rig.baseline_m, summary.rectified_by_reader ? " (rectified by the reader)" : "",
                summary.num_frames, summary.first_timestamp_s, summary.last_timestamp_s);
  std::string out = text;
  if (summary.num_frames_checked > 0) {
    out += ", " + std::to_string(summary.num_frames_readable) + " of " +
           std::to_string(summary.num_frames_checked) + " read cleanly";
  }
  if (summary.median_frame_interval_s > 0.0) {
    std::snprintf(text, sizeof(text), "\nframe timing: median interval %.1f ms",
                  1000.0 * summary.median_frame_interval_s);
    out += text;
    if (summary.num_frame_gaps > 0) {
      std::snprintf(text, sizeof(text),
                    ", %d gaps of two or more missing frames (the longest %.3f s, before the "
                    "frame on line %d)",
                    summary.num_frame_gaps, summary.longest_frame_gap_s,
                    summary.longest_frame_gap_line);
      out += text;
    } else {
      out += ", no missing frames";
    }
  }
  if (summary.has_gps) {
    std::snprintf(text, sizeof(text), "\ngps: %d fixes, %.3f s to %.3f s, median interval %.1f ms",
                  summary.num_gps_fixes, summary.first_gps_s, summary.last_gps_s,
                  1000.0 * summary.median_gps_interval_s);
    out += text;
  } else {
    out += "\ngps: none";
  }
  out += "\ngroundtruth: " + (summary.has_groundtruth
                                 ? std::to_string(summary.num_groundtruth_poses) + " poses"
                                 : std::string("none"));
  out += "\nwarnings: " + std::to_string(summary.warnings.size()) + "\n";
  for (const InputWarning& warning : summary.warnings) {
    out += "  " + ToString(warning) + "\n";
  }
  return out;
}

}  // namespace pavemap
