#include "io/flight_reader.h"

#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>

#include "io/csv.h"

namespace pavemap {
namespace fs = std::filesystem;

const char* ToString(FlightLayout layout) {
  switch (layout) {
    case FlightLayout::kAuto:
      return "auto";
    case FlightLayout::kPavemap:
      return "pavemap";
    case FlightLayout::kKitti:
      return "kitti";
    case FlightLayout::kEuroc:
      return "euroc";
  }
  return "?";
}

FlightLayout ParseFlightLayout(const std::string& name, const std::string& context) {
  for (FlightLayout layout : {FlightLayout::kAuto, FlightLayout::kPavemap, FlightLayout::kKitti,
                              FlightLayout::kEuroc}) {
    if (name == ToString(layout)) return layout;
  }
  throw InputError(context + ": unknown flight layout '" + name +
                   "' (expected auto, pavemap, kitti or euroc)");
}

FlightLayout DetectFlightLayout(const std::string& flight_dir) {
  const fs::path dir(flight_dir);
  if (fs::exists(dir / "calibration.json") || fs::exists(dir / "frames.csv")) {
    return FlightLayout::kPavemap;
  }
  if (fs::is_directory(dir / "image_0") && fs::exists(dir / "times.txt")) {
    return FlightLayout::kKitti;
  }
  if (fs::is_directory(dir / "mav0" / "cam0")) return FlightLayout::kEuroc;
  return FlightLayout::kAuto;
}

FlightReader::FlightReader(const std::string& flight_dir, const FlightReaderOptions& options)
    : flight_dir_(flight_dir), options_(options) {
  if (!fs::exists(flight_dir_)) ThrowInputError(flight_dir_, "no such flight directory");
  if (!fs::is_directory(flight_dir_)) ThrowInputError(flight_dir_, "is not a directory");
  layout_ = options_.layout;
  if (layout_ == FlightLayout::kAuto) {
    layout_ = DetectFlightLayout(flight_dir_);
    if (layout_ == FlightLayout::kAuto) {
      ThrowInputError(flight_dir_,
                      "not a flight directory: expected calibration.json + frames.csv "
                      "(pavemap), image_0/ + times.txt (KITTI) or mav0/cam0 (EuRoC)");
    }
  }
  switch (layout_) {
    case FlightLayout::kPavemap:
      OpenPavemapLayout();
      break;
    case FlightLayout::kKitti:
      OpenKittiLayout();
      break;
    case FlightLayout::kEuroc:
      OpenEurocLayout();
      break;
    case FlightLayout::kAuto:
      break;
  }
  if (frames_.empty()) ThrowInputError(flight_dir_, "empty sequence: the flight has no frames");
  // The first frame must be readable whatever the policy: it tells whether the flight is
  // usable at all (wrong calibration size, wrong folder).
  StereoFrame first;
  std::string problem;
  if (!ReadImagePair(frames_.front(), &first, &problem)) {
    ThrowInputError(frames_.front().left_path, problem);
  }
}

FlightReader::~FlightReader() = default;
FlightReader::FlightReader(FlightReader&&) noexcept = default;

void FlightReader::OpenPavemapLayout() {
  const fs::path dir(flight_dir_);
  calibration_ = ReadCalibrationJson((dir / "calibration.json").string());
  const std::string frames_path = (dir / "frames.csv").string();
  CsvTable table = ReadCsv(frames_path);
  table.RequireColumns({"timestamp_s", "left", "right"});
  for (int row = 0; row < table.num_rows(); ++row) {
    FrameRecord record;
    record.index = static_cast<int>(frames_.size());
    record.line = table.line(row);
    record.timestamp_s = table.GetDouble(row, "timestamp_s");
    record.left_path = (dir / table.GetString(row, "left")).string();
    record.right_path = (dir / table.GetString(row, "right")).string();
    if (!frames_.empty() && record.timestamp_s <= frames_.back().timestamp_s) {
      ThrowInputError(frames_path, record.line,
                      std::string(record.timestamp_s == frames_.back().timestamp_s
                                      ? "duplicate"
                                      : "non-monotonic") +
                          " timestamp " + std::to_string(record.timestamp_s) +
                          ": timestamps must increase strictly");
    }
    frames_.push_back(record);
  }
}

bool FlightReader::ReadImagePair(const FrameRecord& record, StereoFrame* frame,
                                 std::string* problem) const {
  const StereoRig& rig = calibration_.rig;
  cv::Mat images[2];
  const std::string* paths[2] = {&record.left_path, &record.right_path};
  for (int side = 0; side < 2; ++side) {
    if (!fs::exists(*paths[side])) {
      *problem = *paths[side] + ": image missing (frame " + std::to_string(record.index) + ")";
      return false;
    }
    // IMREAD_UNCHANGED keeps colour for the map; a truncated or corrupt file reads as empty.
    images[side] = cv::imread(*paths[side], cv::IMREAD_UNCHANGED);
    if (images[side].empty()) {
      *problem = *paths[side] + ": image unreadable or truncated (frame " +
                 std::to_string(record.index) + ")";
      return false;
    }
    if (images[side].depth() != CV_8U) {
      *problem = *paths[side] + ": expected an 8-bit image";
      return false;
    }
  }
  if (images[0].size() != images[1].size()) {
    *problem = record.right_path + ": size " + std::to_string(images[1].cols) + "x" +
               std::to_string(images[1].rows) + " differs from the left image's " +
               std::to_string(images[0].cols) + "x" + std::to_string(images[0].rows);
    return false;
  }
  if (images[0].cols != rig.width || images[0].rows != rig.height) {
    *problem = record.left_path + ": image size " + std::to_string(images[0].cols) + "x" +
               std::to_string(images[0].rows) + " differs from the calibration's " +
               std::to_string(rig.width) + "x" + std::to_string(rig.height);
    return false;
  }
  cv::Mat gray[2];
  cv::Mat left_color;
  for (int side = 0; side < 2; ++side) {
    const cv::Mat& image = images[side];
    if (image.channels() == 1) {
      gray[side] = image;
    } else {
      cv::cvtColor(image, gray[side],
                   image.channels() == 4 ? cv::COLOR_BGRA2GRAY : cv::COLOR_BGR2GRAY);
    }
  }
  if (options_.keep_color) {
    if (images[0].channels() == 1) {
      cv::cvtColor(images[0], left_color, cv::COLOR_GRAY2BGR);
    } else if (images[0].channels() == 4) {
      cv::cvtColor(images[0], left_color, cv::COLOR_BGRA2BGR);
    } else {
      left_color = images[0];
    }
  }
  if (calibration_.needs_rectification) {
    cv::Mat rectified;
    cv::remap(gray[0], rectified, calibration_.left_map1, calibration_.left_map2, cv::INTER_LINEAR);
    gray[0] = rectified;
    cv::remap(gray[1], rectified, calibration_.right_map1, calibration_.right_map2,
              cv::INTER_LINEAR);
    gray[1] = rectified;
    if (!left_color.empty()) {
      cv::remap(left_color, rectified, calibration_.left_map1, calibration_.left_map2,
                cv::INTER_LINEAR);
      left_color = rectified;
    }
  }
  frame->index = record.index;
  frame->timestamp_s = record.timestamp_s;
  frame->left_gray = gray[0];
  frame->right_gray = gray[1];
  frame->left_color = left_color;
  return true;
}

bool FlightReader::LoadFrame(int i, StereoFrame* frame) {
  const FrameRecord& record = frames_.at(i);
  std::string problem;
  if (ReadImagePair(record, frame, &problem)) return true;
  if (options_.bad_frame_policy == BadInputPolicy::kStrict) throw InputError(problem);
  warnings_.push_back({record.left_path, record.line, problem + "; frame skipped"});
  return false;
}

std::string FlightReader::gps_path() const {
  const fs::path path = fs::path(flight_dir_) / "gps.csv";
  return fs::exists(path) ? path.string() : std::string();
}

std::string FlightReader::groundtruth_dir() const {
  const fs::path path = fs::path(flight_dir_) / "groundtruth";
  return fs::is_directory(path) ? path.string() : std::string();
}

std::string FlightReader::groundtruth_poses_path() const {
  const fs::path path = fs::path(flight_dir_) / "groundtruth" / "poses.tum";
  return fs::exists(path) ? path.string() : std::string();
}

void FlightReader::OpenKittiLayout() {
  ThrowInputError(flight_dir_, "the KITTI layout reader is not available yet");
}

void FlightReader::OpenEurocLayout() {
  ThrowInputError(flight_dir_, "the EuRoC layout reader is not available yet");
}

}  // namespace pavemap
