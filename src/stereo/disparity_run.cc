#include "stereo/disparity_run.h"

#include <glog/logging.h>

#include <cstdio>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "core/progress.h"
#include "core/timer.h"
#include "io/atomic_write.h"
#include "io/json_file.h"
#include "stereo/stereo_io.h"
#include "stereo/stereo_matcher.h"

namespace pavemap {
namespace {

std::string FrameName(int index) {
  char name[32];
  std::snprintf(name, sizeof(name), "%06d", index);
  return name;
}

}  // namespace

void DisparityOptions::Check() const {
  if (flight_dir.empty()) throw InputError("disparity: the flight directory is empty");
  if (output_dir.empty()) throw InputError("disparity: the output directory (-o) is empty");
  if (frame_step < 1) throw InputError("disparity: frame_step must be >= 1");
  if (max_frames < 0) throw InputError("disparity: max_frames must be >= 0");
  input.Check();
  try {
    stereo.Check();
  } catch (const std::invalid_argument& error) {
    throw InputError(std::string("disparity: ") + error.what());
  }
}

DisparitySummary RunDisparity(const DisparityOptions& options) {
  options.Check();
  FlightReaderOptions input = options.input;
  input.keep_color = false;
  FlightReader reader(options.flight_dir, input);
  const StereoMatcher matcher(reader.rig(), options.stereo);
  LOG(INFO) << "disparity: " << reader.num_frames() << " frames of " << options.flight_dir
            << ", SGBM " << ToString(options.stereo.mode) << ", disparities ["
            << matcher.min_disparity() << ", "
            << matcher.min_disparity() + matcher.num_disparities() << ")";

  CreateDirectories(options.output_dir);
  if (options.write_maps) {
    CreateDirectories(options.output_dir + "/disparity");
    CreateDirectories(options.output_dir + "/normals");
    CreateDirectories(options.output_dir + "/normals_color");
  }
  WriteJsonFile(options.output_dir + "/stereo_options.json", StereoOptionsToJson(options.stereo));

  DisparitySummary summary;
  std::vector<PlaneRecord> records;
  std::vector<int> selected;
  for (int i = 0; i < reader.num_frames(); i += options.frame_step) {
    if (options.max_frames > 0 && static_cast<int>(selected.size()) >= options.max_frames) break;
    selected.push_back(i);
  }
  ProgressReporter progress("disparity", static_cast<long>(selected.size()));
  double disparity_ms = 0.0, plane_ms = 0.0;
  StereoOutputs outputs;
  outputs.plane = false;  // planes.csv holds the per-frame fast path the pipeline uses
  outputs.normals = options.write_maps;
  for (size_t k = 0; k < selected.size(); ++k) {
    const int i = selected[k];
    PlaneRecord record;
    record.frame = i;
    record.timestamp_s = reader.frames()[i].timestamp_s;
    StereoFrame frame;
    if (!reader.LoadFrame(i, &frame)) {
      record.plane.invalid_reason = "frame could not be read";
      ++summary.failed_frames;
    } else if (const std::string problem = matcher.CheckPair(frame.left_gray, frame.right_gray);
               !problem.empty()) {
      record.plane.invalid_reason = "stereo matching failed: " + problem;
      ++summary.failed_frames;
      summary.warnings.push_back(
          {reader.frames()[i].left_path, reader.frames()[i].line, record.plane.invalid_reason});
      LOG(WARNING) << "frame " << i << ": " << record.plane.invalid_reason;
    } else {
      Timer timer;
      record.plane = matcher.ComputeGroundPlane(frame.left_gray, frame.right_gray);
      plane_ms += timer.ElapsedMs();
      if (options.write_maps) {
        timer.Restart();
        const FrameStereo stereo = matcher.Compute(frame.left_gray, frame.right_gray, outputs);
        disparity_ms += timer.ElapsedMs();
        if (stereo.ok) {
          const std::string name = FrameName(i);
          WriteDisparityPng(options.output_dir + "/disparity/" + name + ".png", stereo.disparity);
          WriteNormalMapNpy(options.output_dir + "/normals/" + name + ".npy", stereo.normals);
          AtomicFile color(options.output_dir + "/normals_color/" + name + ".png");
          if (!cv::imwrite(color.temp_path(), NormalMapToColor(stereo.normals))) {
            throw std::runtime_error(color.final_path() + ": could not write");
          }
          color.Commit();
        }
      }
      if (!record.plane.valid) {
        LOG(WARNING) << "frame " << i << ": ground plane invalid: " << record.plane.invalid_reason;
      }
    }
    if (record.plane.valid) ++summary.valid_planes;
    records.push_back(record);
    ++summary.frames_processed;
    progress.Update(static_cast<long>(k + 1));
  }
  progress.Finish();
  for (const InputWarning& warning : reader.warnings()) summary.warnings.push_back(warning);
  const double n = std::max(1, summary.frames_processed);
  summary.mean_disparity_ms = disparity_ms / n;
  summary.mean_plane_ms = plane_ms / n;
  WritePlanesCsv(options.output_dir + "/planes.csv", records);

  nlohmann::ordered_json report;
  report["flight"] = options.flight_dir;
  report["frames_processed"] = summary.frames_processed;
  report["valid_planes"] = summary.valid_planes;
  report["failed_frames"] = summary.failed_frames;
  report["mean_ground_plane_ms"] = summary.mean_plane_ms;
  report["mean_dense_stereo_ms"] = summary.mean_disparity_ms;
  report["disparity_range_px"] = {matcher.min_disparity(),
                                  matcher.min_disparity() + matcher.num_disparities()};
  nlohmann::ordered_json warnings = nlohmann::ordered_json::array();
  for (const InputWarning& w : summary.warnings) {
    warnings.push_back({{"file", w.file}, {"line", w.line}, {"message", w.message}});
  }
  report["warnings"] = warnings;
  WriteJsonFile(options.output_dir + "/disparity_report.json", report);
  LOG(INFO) << "disparity: " << summary.valid_planes << "/" << summary.frames_processed
            << " valid planes, ground plane " << summary.mean_plane_ms << " ms/frame, dense "
            << summary.mean_disparity_ms << " ms/frame";
  return summary;
}

}  // namespace pavemap
