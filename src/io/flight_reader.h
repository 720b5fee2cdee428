#pragma once

#include <memory>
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
  // Directory layout; "auto" detects it.
  FlightLayout layout = FlightLayout::kAuto;
  // A corrupt frame inside the flight: fail (strict) or drop it with a warning (skip).
  BadInputPolicy bad_frame_policy = BadInputPolicy::kSkip;
  // Keep the colour image of the left camera (for map colours) besides the gray one.
  bool keep_color = true;

  void Check() const {}
};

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
// images in memory). Validation on Open: the directory and calibration exist and parse, the
// frame list is well formed with strictly increasing timestamps and is not empty, and the
// first frame's images exist with the calibrated size. Each later frame is checked on Load.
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
  const std::vector<InputWarning>& warnings() const { return warnings_; }

  // Paths of the optional parts (empty when absent).
  std::string gps_path() const;
  std::string groundtruth_poses_path() const;
  std::string groundtruth_dir() const;

 private:
  void OpenPavemapLayout();
  void OpenKittiLayout();
  void OpenEurocLayout();
  // Throws InputError (strict) or fills `problem` and returns false (skip).
  bool ReadImagePair(const FrameRecord& record, StereoFrame* frame, std::string* problem) const;

  std::string flight_dir_;
  FlightReaderOptions options_;
  FlightLayout layout_ = FlightLayout::kPavemap;
  Calibration calibration_;
  std::vector<FrameRecord> frames_;
  std::vector<InputWarning> warnings_;
};

// Detects the layout of a directory; kAuto when it is none we know.
FlightLayout DetectFlightLayout(const std::string& flight_dir);

}  // namespace pavemap
