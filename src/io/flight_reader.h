#pragma once

#include <memory>
#include <nlohmann/json_fwd.hpp>
#include <opencv2/core/mat.hpp>
#include <string>
#include <vector>

#include "core/error.h"
#include "io/calibration.h"

namespace pavemap {

// The on-disk layouts we read as flights.
enum class FlightLayout {
  kAuto,     // detect from the directory's contents
  kPavemap,  // calibration.json + frames.csv + left/ right/ (DESIGN.md)
  kKitti,    // KITTI odometry: image_0/ image_1/ times.txt calib.txt
  kEuroc,    // EuRoC MAV: mav0/cam0 mav0/cam1 with sensor.yaml
};
const char* ToString(FlightLayout layout);
FlightLayout ParseFlightLayout(const std::string& name, const std::string& context);

struct FlightReaderOptions {
  // Directory layout; "auto" detects it (pavemap, then KITTI, then EuRoC).
  FlightLayout layout = FlightLayout::kAuto;
  // A corrupt frame inside the flight (missing, unreadable or truncated image, wrong size):
  // fail (strict) or drop it with a warning that names the frame list's line (skip).
  BadInputPolicy bad_frame_policy = BadInputPolicy::kSkip;
  // A bad gps.csv row (non-numeric, NaN, latitude/longitude out of range, unsorted time):
  // fail (strict) or drop the row with a warning that names its line (skip). Read by the
  // stages that load gps.csv (ReadGpsCsv in src/geo).
  BadInputPolicy bad_gps_row_policy = BadInputPolicy::kSkip;
  // Keep the colour image of the left camera (for map colours) besides the gray one.
  bool keep_color = true;

  // Every combination is valid; kept for the options pattern (throws std::invalid_argument).
  void Check() const {}
};
// The "input" section of the pipeline config. FromJson rejects unknown keys (InputError
// naming `context` and the key).
nlohmann::ordered_json FlightReaderOptionsToJson(const FlightReaderOptions& options);
void FlightReaderOptionsFromJson(const nlohmann::json& json, const std::string& context,
                                 FlightReaderOptions* options);

// One row of the frame list: where the images are, not the images themselves.
struct FrameRecord {
  int index = 0;  // position in the flight's frame list
  double timestamp_s = 0.0;
  std::string left_path;
  std::string right_path;
  int line = 0;  // line of frames.csv (or the layout's list file), for messages
};

struct StereoFrame {
  int index = 0;
  double timestamp_s = 0.0;
  cv::Mat left_gray;   // CV_8UC1, rectified
  cv::Mat right_gray;  // CV_8UC1, rectified
  cv::Mat left_color;  // CV_8UC3 (BGR), rectified; gray replicated for gray input
};

// Opens and validates a flight directory, then streams its frames one at a time (never all
// images in memory). Validation on open: the directory and calibration exist and parse, the
// frame list is well formed with strictly increasing timestamps and is not empty, the first
// readable frame has the calibrated size (a size mismatch there is always an error: the
// calibration does not belong to the images), and under `strict` every listed image exists
// (so a long run does not fail after an hour). Each frame's pixels are checked on LoadFrame.
//
// Layouts (docs/flight_format.md):
//   pavemap  calibration.json, frames.csv, left/, right/, optional gps.csv, groundtruth/
//   kitti    image_0/ image_1/ (%06d.png), times.txt (seconds), calib.txt (P0, P1: fx, fy,
//            cx, cy; baseline = -(P1[0,3] - P0[0,3]) / P1[0,0]); image size from image 0
//   euroc    mav0/cam{0,1}/data.csv (ns timestamps, file names), data/, sensor.yaml
//            (intrinsics, radial-tangential distortion, T_BS); rectified here
// An image file as cv::imread(path, cv::IMREAD_UNCHANGED) reads it (empty when missing,
// unreadable or corrupt). 8-bit gray PNGs, what our flights hold, take a faster decoder
// (libdeflate for the zlib stream, when the build found it) with the same pixels.
cv::Mat ReadFlightImage(const std::string& path);

class FlightReader {
 public:
  FlightReader(const std::string& flight_dir, const FlightReaderOptions& options);
  ~FlightReader();
  FlightReader(FlightReader&&) noexcept;

  const std::string& flight_dir() const { return flight_dir_; }
  FlightLayout layout() const { return layout_; }
  const StereoRig& rig() const { return calibration_.rig; }
  const Calibration& calibration() const { return calibration_; }
  const std::vector<FrameRecord>& frames() const { return frames_; }
  int num_frames() const { return static_cast<int>(frames_.size()); }

  // Loads frame `i`. A missing, unreadable, truncated or wrongly sized image is an InputError
  // under the strict policy; under skip it returns false and records a warning.
  bool LoadFrame(int i, StereoFrame* frame);
  // The file that lists the frames (frames.csv, times.txt, mav0/cam0/data.csv): the file
  // that FrameRecord::line and the warnings' lines refer to.
  const std::string& frame_list_path() const { return frame_list_path_; }
  const std::vector<InputWarning>& warnings() const { return warnings_; }

  // Paths of the optional parts (empty when absent).
  std::string gps_path() const;
  std::string groundtruth_poses_path() const;
  std::string groundtruth_dir() const;

 private:
  void OpenPavemapLayout();
  void OpenKittiLayout();
  void OpenEurocLayout();
  enum class PairStatus { kOk, kUnreadable, kWrongSize };
  // Reads, converts and rectifies one pair; on failure describes it in `problem`.
  PairStatus ReadImagePair(const FrameRecord& record, StereoFrame* frame,
                           std::string* problem) const;
  void CheckFrameTimestamp(const FrameRecord& record) const;
  void CheckAllImagesExist() const;
  void CheckFirstReadableFrame();

  std::string flight_dir_;
  FlightReaderOptions options_;
  FlightLayout layout_ = FlightLayout::kPavemap;
  Calibration calibration_;
  std::vector<FrameRecord> frames_;
  std::string frame_list_path_;
  std::vector<InputWarning> warnings_;
};

// Detects the layout of a directory; kAuto when it is none we know.
FlightLayout DetectFlightLayout(const std::string& flight_dir);

}  // namespace pavemap
