#include "vo/run_vo.h"

#include <glog/logging.h>

#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>
#include <vector>
#include <stdexcept>

#include "ba/sparse_map_io.h"
#include "core/progress.h"
#include "core/timer.h"
#include "io/atomic_write.h"
#include "io/json_file.h"
#include "io/trajectory_io.h"

namespace pavemap {

void VoRunOptions::Check() const {
  if (flight_dir.empty()) throw std::invalid_argument("field 'flight_dir': expected a directory");
  if (output_dir.empty()) throw std::invalid_argument("field 'output_dir': expected a directory");
  if (max_frames < 0) throw std::invalid_argument("field 'max_frames': expected >= 0");
  input.Check();
  vo.Check();
}

VoRunSummary RunVo(const VoRunOptions& options, const VoFramePreprocessor& preprocess) {
  options.Check();
  Timer timer;
  FlightReader reader(options.flight_dir, options.input);
  VoRunSummary summary;
  summary.num_frames = reader.num_frames();
  if (options.max_frames > 0) summary.num_frames = std::min(summary.num_frames, options.max_frames);
  CreateDirectories(options.output_dir);
  if (options.verbose) {
    LOG(INFO) << "vo: " << options.flight_dir << ", " << summary.num_frames << " frames, λ = "
              << options.vo.normal_weight;
  }

  StereoOdometry odometry(reader.rig(), options.vo);
  ProgressReporter progress("vo", summary.num_frames);
  const cv::Mat black(reader.rig().height, reader.rig().width, CV_8UC1, cv::Scalar(0));
  for (int i = 0; i < summary.num_frames; ++i) {
    StereoFrame frame;
    VoFrameInput input;
    input.frame_index = reader.frames()[i].index;
    input.timestamp_s = reader.frames()[i].timestamp_s;
    if (reader.LoadFrame(i, &frame)) {
      ++summary.num_loaded;
      input.left_gray = frame.left_gray;
      input.right_gray = frame.right_gray;
      if (preprocess) preprocess(frame, &input);
    } else {
      // A frame that could not be read is an untracked frame: the VO records it in a gap and
      // bridges it like a blacked-out frame.
      input.left_gray = black;
      input.right_gray = black;
    }
    odometry.Track(input);
    if (options.verbose) progress.Update(i + 1);
  }
  if (options.verbose) progress.Finish();

  const SparseMap& map = odometry.map();
  WriteSparseMap(options.output_dir + "/" + kSparseMapFileName, map);
  WriteTumTrajectory(options.output_dir + "/trajectory.tum", odometry.Trajectory());
  WriteTumTrajectory(options.output_dir + "/keyframes.tum", odometry.KeyframeTrajectory());
  const VoReport& report = odometry.report();
  summary.num_tracked = static_cast<int>(map.frames.size());
  summary.num_keyframes = report.num_keyframes;
  summary.num_gaps = static_cast<int>(report.gaps.size());
  summary.seconds = timer.ElapsedSeconds();

  nlohmann::ordered_json json;
  json["flight"] = options.flight_dir;
  json["options"] = VoOptionsToJson(options.vo);
  nlohmann::ordered_json totals;
  totals["num_frames"] = summary.num_frames;
  totals["num_loaded"] = summary.num_loaded;
  totals["num_tracked"] = summary.num_tracked;
  totals["num_keyframes"] = summary.num_keyframes;
  totals["num_landmarks"] = map.landmarks.size();
  totals["num_observations"] = map.observations.size();
  totals["num_gaps"] = summary.num_gaps;
  totals["seconds"] = summary.seconds;
  nlohmann::ordered_json warnings = nlohmann::ordered_json::array();
  for (const InputWarning& warning : reader.warnings()) {
    warnings.push_back({{"file", warning.file}, {"line", warning.line}, {"message", warning.message}});
  }
  totals["input_warnings"] = warnings;
  // Frames missing from the frame list itself (dropped by the recorder): a time step longer
  // than 1.5 median steps. The VO bridges them with the time-scaled motion model.
  nlohmann::ordered_json dropped = nlohmann::ordered_json::array();
  std::vector<double> steps;
  for (int i = 1; i < summary.num_frames; ++i) {
    steps.push_back(reader.frames()[i].timestamp_s - reader.frames()[i - 1].timestamp_s);
  }
  if (!steps.empty()) {
    std::vector<double> sorted = steps;
    std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
    const double median_step = sorted[sorted.size() / 2];
    for (size_t i = 0; i < steps.size(); ++i) {
      if (median_step > 0.0 && steps[i] > 1.5 * median_step) {
        dropped.push_back({{"after_frame", reader.frames()[i].index},
                           {"before_frame", reader.frames()[i + 1].index},
                           {"missing_frames", std::lround(steps[i] / median_step) - 1},
                           {"gap_s", steps[i]}});
      }
    }
  }
  totals["dropped_frames"] = dropped;
  json["summary"] = totals;
  json["report"] = VoReportToJson(report);
  WriteJsonFile(options.output_dir + "/" + kVoReportFileName, json);
  if (options.verbose) {
    LOG(INFO) << "vo: tracked " << summary.num_tracked << "/" << summary.num_frames << " frames, "
              << summary.num_keyframes << " keyframes, " << map.landmarks.size()
              << " landmarks, " << summary.num_gaps << " gaps, " << summary.seconds << " s";
  }
  return summary;
}

}  // namespace pavemap
