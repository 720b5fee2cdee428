#include "io/flight_reader.h"

#include <Eigen/LU>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <opencv2/core/persistence.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>

#include "core/json_fields.h"
#include "io/csv.h"

#ifdef PAVEMAP_HAVE_LIBDEFLATE
#include <libdeflate.h>

#include <cstring>
#endif

namespace pavemap {
namespace fs = std::filesystem;
namespace {

#ifdef PAVEMAP_HAVE_LIBDEFLATE
uint32_t BigEndian32(const uint8_t* p) {
  return (uint32_t{p[0]} << 24) | (uint32_t{p[1]} << 16) | (uint32_t{p[2]} << 8) | p[3];
}

// Decodes an 8-bit gray, non-interlaced PNG held in `file`; false for anything else (any other
// colour type or bit depth, a palette or transparency chunk, an unknown critical chunk, a bad
// CRC, truncated or corrupt data), which the caller leaves to cv::imread.
bool DecodeGrayPng(const std::vector<uint8_t>& file, cv::Mat* image) {
  static constexpr uint8_t kSignature[8] = {137, 80, 78, 71, 13, 10, 26, 10};
  if (file.size() < 8 || std::memcmp(file.data(), kSignature, 8) != 0) return false;
  thread_local std::vector<uint8_t> compressed, filtered;
  compressed.clear();
  uint32_t width = 0, height = 0;
  bool header = false, end = false;
  for (size_t pos = 8; pos + 12 <= file.size();) {
    const uint32_t length = BigEndian32(&file[pos]);
    if (length > file.size() - pos - 12) return false;  // truncated
    const uint8_t* type = &file[pos + 4];
    const uint8_t* data = &file[pos + 8];
    // The CRC covers the type and the data; libpng rejects a file whose CRC is wrong.
    if (libdeflate_crc32(0, type, 4 + length) != BigEndian32(data + length)) return false;
    if (std::memcmp(type, "IHDR", 4) == 0) {
      // 8-bit gray (colour type 0), deflate, adaptive filtering, not interlaced.
      if (length != 13 || data[8] != 8 || data[9] != 0 || data[10] != 0 || data[11] != 0 ||
          data[12] != 0) {
        return false;
      }
      width = BigEndian32(data);
      height = BigEndian32(data + 4);
      header = true;
    } else if (std::memcmp(type, "IDAT", 4) == 0) {
      compressed.insert(compressed.end(), data, data + length);
    } else if (std::memcmp(type, "IEND", 4) == 0) {
      end = true;
      break;
    } else if ((type[0] & 0x20) == 0 || std::memcmp(type, "tRNS", 4) == 0 ||
               std::memcmp(type, "sBIT", 4) == 0) {
      return false;  // a critical chunk we do not know, or one that changes the pixels
    }
    pos += 12 + length;
  }
  if (!header || !end || width == 0 || height == 0 || width > (1u << 16) || height > (1u << 16)) {
    return false;
  }
  const size_t row_bytes = width;
  filtered.resize((row_bytes + 1) * height);
  struct Decompressor {
    libdeflate_decompressor* handle = libdeflate_alloc_decompressor();
    ~Decompressor() { libdeflate_free_decompressor(handle); }
  };
  thread_local Decompressor decompressor;
  size_t size = 0;
  if (decompressor.handle == nullptr ||
      libdeflate_zlib_decompress(decompressor.handle, compressed.data(), compressed.size(),
                                 filtered.data(), filtered.size(), &size) != LIBDEFLATE_SUCCESS ||
      size != filtered.size()) {
    return false;
  }
  // Undo the per-row filters (PNG specification, section 9; one byte per pixel).
  cv::Mat decoded(static_cast<int>(height), static_cast<int>(width), CV_8UC1);
  const std::vector<uint8_t> zero_row(row_bytes, 0);
  for (uint32_t y = 0; y < height; ++y) {
    const uint8_t* in = &filtered[y * (row_bytes + 1)];
    const uint8_t filter = *in++;
    uint8_t* row = decoded.ptr<uint8_t>(static_cast<int>(y));
    const uint8_t* up = y > 0 ? decoded.ptr<uint8_t>(static_cast<int>(y) - 1) : zero_row.data();
    switch (filter) {
      case 0:  // None
        std::memcpy(row, in, row_bytes);
        break;
      case 1:  // Sub
        row[0] = in[0];
        for (size_t x = 1; x < row_bytes; ++x) row[x] = static_cast<uint8_t>(in[x] + row[x - 1]);
        break;
      case 2:  // Up
        for (size_t x = 0; x < row_bytes; ++x) row[x] = static_cast<uint8_t>(in[x] + up[x]);
        break;
      case 3:  // Average
        row[0] = static_cast<uint8_t>(in[0] + (up[0] >> 1));
        for (size_t x = 1; x < row_bytes; ++x) {
          row[x] = static_cast<uint8_t>(in[x] + ((row[x - 1] + up[x]) >> 1));
        }
        break;
      case 4: {  // Paeth; the left neighbour stays in a register (the loop is sequential)
        int a = row[0] = static_cast<uint8_t>(in[0] + up[0]);
        for (size_t x = 1; x < row_bytes; ++x) {
          const int b = up[x], c = up[x - 1];
          const int pa = std::abs(b - c), pb = std::abs(a - c), pc = std::abs(a + b - 2 * c);
          const int predictor = (pa <= pb && pa <= pc) ? a : (pb <= pc ? b : c);
          a = row[x] = static_cast<uint8_t>(in[x] + predictor);
        }
        break;
      }
      default:
        return false;
    }
  }
  *image = decoded;
  return true;
}
#endif

}  // namespace

cv::Mat ReadFlightImage(const std::string& path) {
#ifdef PAVEMAP_HAVE_LIBDEFLATE
  // Our flights are 8-bit gray PNGs, and zlib's inflate was a fifth of the VO stage's CPU:
  // libdeflate inflates the same stream about twice as fast. The pixels are those of
  // cv::imread (tested); any other file goes to cv::imread.
  if (path.size() >= 4 && path.compare(path.size() - 4, 4, ".png") == 0) {
    thread_local std::vector<uint8_t> file;
    if (std::FILE* in = std::fopen(path.c_str(), "rb")) {
      file.clear();
      uint8_t buffer[1 << 16];
      for (size_t n; (n = std::fread(buffer, 1, sizeof(buffer), in)) > 0;) {
        file.insert(file.end(), buffer, buffer + n);
      }
      std::fclose(in);
      cv::Mat image;
      if (DecodeGrayPng(file, &image)) return image;
    }
  }
#endif
  return cv::imread(path, cv::IMREAD_UNCHANGED);
}

namespace {

std::string SizeText(int width, int height) {
  return std::to_string(width) + "x" + std::to_string(height);
}

std::string TrimCell(const std::string& text) {
  const size_t first = text.find_first_not_of(" \t\r");
  if (first == std::string::npos) return "";
  const size_t last = text.find_last_not_of(" \t\r");
  return text.substr(first, last - first + 1);
}

// --- KITTI odometry --------------------------------------------------------------------

// calib.txt lines look like "P0: 7.188560e+02 0 6.071928e+02 0 0 7.188560e+02 ...".
std::map<std::string, std::vector<double>> ReadKittiCalibLines(const std::string& path,
                                                               std::map<std::string, int>* lines) {
  std::ifstream in(path);
  if (!in) ThrowInputError(path, "cannot open (missing or unreadable)");
  std::map<std::string, std::vector<double>> matrices;
  std::string line;
  int line_number = 0;
  while (std::getline(in, line)) {
    ++line_number;
    std::istringstream stream(line);
    std::string key;
    if (!(stream >> key)) continue;
    if (key.back() != ':') {
      ThrowInputError(path, line_number, "expected 'NAME: numbers', got '" + key + "'");
    }
    key.pop_back();
    std::vector<double> values;
    std::string token;
    while (stream >> token) {
      double value;
      if (!ParseFiniteDouble(token, &value)) {
        ThrowInputError(path, line_number,
                        "'" + key + "': expected finite numbers, got '" + token + "'");
      }
      values.push_back(value);
    }
    matrices[key] = values;
    (*lines)[key] = line_number;
  }
  return matrices;
}

// --- EuRoC MAV -------------------------------------------------------------------------

struct EurocCamera {
  cv::Mat k;           // 3x3
  cv::Mat distortion;  // 1x4 radtan
  Eigen::Matrix4d body_from_cam = Eigen::Matrix4d::Identity();
  int width = 0;
  int height = 0;
};

// sensor.yaml is YAML 1.2 without OpenCV's "%YAML:1.0" directive, which cv::FileStorage
// needs; with it prepended, OpenCV's parser reads the file as written by the EuRoC tools.
EurocCamera ReadEurocSensorYaml(const std::string& path) {
  std::ifstream in(path);
  if (!in) ThrowInputError(path, "cannot open (missing or unreadable)");
  std::stringstream buffer;
  buffer << in.rdbuf();
  std::string text = buffer.str();
  if (text.rfind("%YAML", 0) != 0) text = "%YAML:1.0\n" + text;
  cv::FileStorage storage;
  try {
    storage.open(text, cv::FileStorage::READ | cv::FileStorage::MEMORY | cv::FileStorage::FORMAT_YAML);
  } catch (const cv::Exception& error) {
    ThrowInputError(path, std::string("malformed YAML: ") + error.err);
  }
  if (!storage.isOpened()) ThrowInputError(path, "malformed YAML");
  const auto read_numbers = [&](const cv::FileNode& node, const std::string& field,
                                size_t count) {
    if (node.empty()) ThrowInputError(path, "missing field '" + field + "'");
    std::vector<double> values;
    bool ok = node.isSeq() && node.size() == count;
    if (ok) {
      for (const cv::FileNode& element : node) {
        if (!element.isReal() && !element.isInt()) ok = false;
      }
    }
    if (ok) node >> values;
    if (!ok || values.size() != count) {
      ThrowInputError(path, "field '" + field + "': expected a list of " + std::to_string(count) +
                                " numbers");
    }
    return values;
  };
  const auto read_string = [&](const char* field) {
    const cv::FileNode node = storage[field];
    if (node.empty() || !node.isString()) {
      ThrowInputError(path, std::string("field '") + field + "': expected a string");
    }
    return static_cast<std::string>(node);
  };
  EurocCamera camera;
  const std::string model = read_string("camera_model");
  if (model != "pinhole") {
    ThrowInputError(path, "field 'camera_model': expected 'pinhole', got '" + model + "'");
  }
  const std::string distortion_model = read_string("distortion_model");
  if (distortion_model != "radial-tangential" && distortion_model != "radtan") {
    ThrowInputError(path, "field 'distortion_model': expected 'radial-tangential', got '" +
                              distortion_model + "'");
  }
  const std::vector<double> resolution = read_numbers(storage["resolution"], "resolution", 2);
  camera.width = static_cast<int>(resolution[0]);
  camera.height = static_cast<int>(resolution[1]);
  if (camera.width <= 0 || camera.height <= 0 || camera.width != resolution[0] ||
      camera.height != resolution[1]) {
    ThrowInputError(path, "field 'resolution': expected [width, height] as positive integers");
  }
  const std::vector<double> intrinsics = read_numbers(storage["intrinsics"], "intrinsics", 4);
  if (!(intrinsics[0] > 0.0) || !(intrinsics[1] > 0.0)) {
    ThrowInputError(path, "field 'intrinsics': expected positive focal lengths [fu, fv, cu, cv]");
  }
  camera.k = (cv::Mat_<double>(3, 3) << intrinsics[0], 0.0, intrinsics[2], 0.0, intrinsics[1],
              intrinsics[3], 0.0, 0.0, 1.0);
  const std::vector<double> distortion =
      read_numbers(storage["distortion_coefficients"], "distortion_coefficients", 4);
  camera.distortion = cv::Mat(1, 4, CV_64F, const_cast<double*>(distortion.data())).clone();
  const cv::FileNode t_bs = storage["T_BS"];
  if (t_bs.empty() || !t_bs.isMap()) ThrowInputError(path, "missing field 'T_BS'");
  const std::vector<double> matrix = read_numbers(t_bs["data"], "T_BS.data", 16);
  for (int i = 0; i < 16; ++i) camera.body_from_cam(i / 4, i % 4) = matrix[i];
  return camera;
}

struct EurocImageRow {
  int64_t timestamp_ns = 0;
  std::string file_name;
  int line = 0;
};

// data.csv: "#timestamp [ns],filename" then "1403636579763555584,1403636579763555584.png".
std::vector<EurocImageRow> ReadEurocDataCsv(const std::string& path) {
  std::ifstream in(path);
  if (!in) ThrowInputError(path, "cannot open (missing or unreadable)");
  std::vector<EurocImageRow> rows;
  std::string line;
  int line_number = 0;
  while (std::getline(in, line)) {
    ++line_number;
    const std::string trimmed = TrimCell(line);
    if (trimmed.empty() || trimmed[0] == '#') continue;
    const size_t comma = trimmed.find(',');
    if (comma == std::string::npos) {
      ThrowInputError(path, line_number, "expected 'timestamp_ns,filename'");
    }
    const std::string stamp = TrimCell(trimmed.substr(0, comma));
    EurocImageRow row;
    row.file_name = TrimCell(trimmed.substr(comma + 1));
    row.line = line_number;
    size_t used = 0;
    try {
      row.timestamp_ns = std::stoll(stamp, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (used == 0 || used != stamp.size() || row.timestamp_ns < 0) {
      ThrowInputError(path, line_number,
                      "expected a timestamp in integer nanoseconds, got '" + stamp + "'");
    }
    if (row.file_name.empty()) ThrowInputError(path, line_number, "empty file name");
    if (!rows.empty() && row.timestamp_ns <= rows.back().timestamp_ns) {
      ThrowInputError(path, line_number,
                      std::string(row.timestamp_ns == rows.back().timestamp_ns ? "duplicate"
                                                                               : "non-monotonic") +
                          " timestamp " + stamp + " ns: timestamps must increase strictly");
    }
    rows.push_back(row);
  }
  return rows;
}

cv::Mat ToCvMat3(const Eigen::Matrix3d& m) {
  cv::Mat out(3, 3, CV_64F);
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) out.at<double>(r, c) = m(r, c);
  }
  return out;
}

}  // namespace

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

nlohmann::ordered_json FlightReaderOptionsToJson(const FlightReaderOptions& options) {
  nlohmann::ordered_json j;
  j["layout"] = ToString(options.layout);
  j["bad_frame_policy"] = ToString(options.bad_frame_policy);
  j["bad_gps_row_policy"] = ToString(options.bad_gps_row_policy);
  j["keep_color"] = options.keep_color;
  return j;
}

void FlightReaderOptionsFromJson(const nlohmann::json& json, const std::string& context,
                                 FlightReaderOptions* options) {
  JsonObjectReader reader(json, context);
  std::string text;
  if (reader.Read("layout", &text)) {
    options->layout = ParseFlightLayout(text, context + ": field 'layout'");
  }
  if (reader.Read("bad_frame_policy", &text)) {
    options->bad_frame_policy = ParseBadInputPolicy(text, context + ": field 'bad_frame_policy'");
  }
  if (reader.Read("bad_gps_row_policy", &text)) {
    options->bad_gps_row_policy =
        ParseBadInputPolicy(text, context + ": field 'bad_gps_row_policy'");
  }
  reader.Read("keep_color", &options->keep_color);
  reader.Finish();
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
  options_.Check();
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
  if (frames_.empty()) {
    ThrowInputError(frame_list_path_, "empty sequence: the flight lists no frames");
  }
  if (options_.bad_frame_policy == BadInputPolicy::kStrict) CheckAllImagesExist();
  CheckFirstReadableFrame();
}

FlightReader::~FlightReader() = default;
FlightReader::FlightReader(FlightReader&&) noexcept = default;

void FlightReader::CheckFrameTimestamp(const FrameRecord& record) const {
  if (frames_.empty() || record.timestamp_s > frames_.back().timestamp_s) return;
  ThrowInputError(frame_list_path_, record.line,
                  std::string(record.timestamp_s == frames_.back().timestamp_s ? "duplicate"
                                                                               : "non-monotonic") +
                      " timestamp " + std::to_string(record.timestamp_s) +
                      " (previous frame: " + std::to_string(frames_.back().timestamp_s) +
                      "): timestamps must increase strictly");
}

void FlightReader::CheckAllImagesExist() const {
  for (const FrameRecord& record : frames_) {
    for (const std::string* path : {&record.left_path, &record.right_path}) {
      if (!fs::is_regular_file(*path)) {
        ThrowInputError(frame_list_path_, record.line,
                        "image " + *path + " is missing (frame " + std::to_string(record.index) +
                            ")");
      }
    }
  }
}

// The first frame that reads tells whether the calibration belongs to the images: a size
// mismatch there is an error under every policy. Unreadable frames before it are an error
// under strict; under skip they are left for LoadFrame to report.
void FlightReader::CheckFirstReadableFrame() {
  std::string first_problem;
  for (const FrameRecord& record : frames_) {
    StereoFrame frame;
    std::string problem;
    const PairStatus status = ReadImagePair(record, &frame, &problem);
    if (status == PairStatus::kOk) return;
    if (status == PairStatus::kWrongSize ||
        options_.bad_frame_policy == BadInputPolicy::kStrict) {
      ThrowInputError(frame_list_path_, record.line, problem);
    }
    if (first_problem.empty()) first_problem = problem;
  }
  ThrowInputError(frame_list_path_,
                  "no frame of the flight is readable (first problem: " + first_problem + ")");
}

void FlightReader::OpenPavemapLayout() {
  const fs::path dir(flight_dir_);
  calibration_ = ReadCalibrationJson((dir / "calibration.json").string());
  frame_list_path_ = (dir / "frames.csv").string();
  CsvTable table = ReadCsv(frame_list_path_);
  table.RequireColumns({"timestamp_s", "left", "right"});
  for (int row = 0; row < table.num_rows(); ++row) {
    FrameRecord record;
    record.index = static_cast<int>(frames_.size());
    record.line = table.line(row);
    record.timestamp_s = table.GetDouble(row, "timestamp_s");
    for (const char* column : {"left", "right"}) {
      if (table.GetString(row, column).empty()) {
        ThrowInputError(frame_list_path_, record.line,
                        std::string("column '") + column + "': expected an image path");
      }
    }
    record.left_path = (dir / table.GetString(row, "left")).string();
    record.right_path = (dir / table.GetString(row, "right")).string();
    CheckFrameTimestamp(record);
    frames_.push_back(record);
  }
}

void FlightReader::OpenKittiLayout() {
  const fs::path dir(flight_dir_);
  const std::string calib_path = (dir / "calib.txt").string();
  std::map<std::string, int> lines;
  const auto matrices = ReadKittiCalibLines(calib_path, &lines);
  for (const char* key : {"P0", "P1"}) {
    const auto it = matrices.find(key);
    if (it == matrices.end()) {
      ThrowInputError(calib_path, std::string("missing line '") + key +
                                      ":' (expected the 3x4 projection matrix of camera " +
                                      (key[1] == '0' ? "0, left)" : "1, right)"));
    }
    if (it->second.size() != 12) {
      ThrowInputError(calib_path, lines[key],
                      std::string("'") + key + "': expected 12 numbers (row-major 3x4), got " +
                          std::to_string(it->second.size()));
    }
  }
  const std::vector<double>& p0 = matrices.at("P0");
  const std::vector<double>& p1 = matrices.at("P1");
  StereoRig& rig = calibration_.rig;
  calibration_.source = calib_path;
  rig.fx = p0[0];
  rig.fy = p0[5];
  rig.cx = p0[2];
  rig.cy = p0[6];
  // P_i = K [I | t_i] with t_i = -(position of camera i along x) * fx for rectified KITTI.
  rig.baseline_m = p1[0] != 0.0 ? -(p1[3] - p0[3]) / p1[0] : 0.0;
  rig.gps_lever_arm_m.setZero();

  frame_list_path_ = (dir / "times.txt").string();
  std::ifstream in(frame_list_path_);
  if (!in) ThrowInputError(frame_list_path_, "cannot open (missing or unreadable)");
  std::string line;
  int line_number = 0;
  while (std::getline(in, line)) {
    ++line_number;
    const std::string trimmed = TrimCell(line);
    if (trimmed.empty() || trimmed[0] == '#') continue;
    FrameRecord record;
    record.index = static_cast<int>(frames_.size());
    record.line = line_number;
    if (!ParseFiniteDouble(trimmed, &record.timestamp_s)) {
      ThrowInputError(frame_list_path_, line_number,
                      "expected one timestamp in seconds, got '" + trimmed + "'");
    }
    char name[32];
    std::snprintf(name, sizeof(name), "%06d.png", record.index);
    record.left_path = (dir / "image_0" / name).string();
    record.right_path = (dir / "image_1" / name).string();
    CheckFrameTimestamp(record);
    frames_.push_back(record);
  }
  // KITTI's calibration has no image size: take it from the first left image, so that the
  // size checks then compare every frame with the first one.
  if (!frames_.empty()) {
    const std::string& first = frames_.front().left_path;
    const cv::Mat image = fs::is_regular_file(first) ? cv::imread(first, cv::IMREAD_UNCHANGED)
                                                     : cv::Mat();
    if (image.empty()) {
      ThrowInputError(first, "first left image missing or unreadable (the KITTI layout takes "
                             "the image size from it)");
    }
    rig.width = image.cols;
    rig.height = image.rows;
  }
  try {
    rig.Check();
  } catch (const std::invalid_argument& error) {
    ThrowInputError(calib_path, std::string(error.what()) + " (from P0/P1)");
  }
}

void FlightReader::OpenEurocLayout() {
  const fs::path mav0 = fs::path(flight_dir_) / "mav0";
  const EurocCamera left = ReadEurocSensorYaml((mav0 / "cam0" / "sensor.yaml").string());
  const EurocCamera right = ReadEurocSensorYaml((mav0 / "cam1" / "sensor.yaml").string());
  if (left.width != right.width || left.height != right.height) {
    ThrowInputError((mav0 / "cam1" / "sensor.yaml").string(),
                    "field 'resolution': " + SizeText(right.width, right.height) +
                        " differs from cam0's " + SizeText(left.width, left.height));
  }
  // T_BS is body_from_sensor; OpenCV wants x_right = R x_left + t.
  const Eigen::Matrix4d right_from_left = right.body_from_cam.inverse() * left.body_from_cam;
  const cv::Mat rotation = ToCvMat3(right_from_left.topLeftCorner<3, 3>());
  const cv::Mat translation = (cv::Mat_<double>(3, 1) << right_from_left(0, 3),
                               right_from_left(1, 3), right_from_left(2, 3));
  const std::string source = (mav0 / "cam1" / "sensor.yaml").string();
  calibration_ = RectifyStereoPair(left.k, left.distortion, right.k, right.distortion, rotation,
                                   translation, left.width, left.height, source);
  try {
    calibration_.rig.Check();
  } catch (const std::invalid_argument& error) {
    ThrowInputError(source, std::string(error.what()) + " (rectified from cam0/cam1 T_BS)");
  }

  frame_list_path_ = (mav0 / "cam0" / "data.csv").string();
  const std::vector<EurocImageRow> left_rows = ReadEurocDataCsv(frame_list_path_);
  const std::vector<EurocImageRow> right_rows =
      ReadEurocDataCsv((mav0 / "cam1" / "data.csv").string());
  std::map<int64_t, std::string> right_by_time;
  for (const EurocImageRow& row : right_rows) right_by_time[row.timestamp_ns] = row.file_name;
  for (const EurocImageRow& row : left_rows) {
    FrameRecord record;
    record.index = static_cast<int>(frames_.size());
    record.line = row.line;
    record.timestamp_s = 1e-9 * static_cast<double>(row.timestamp_ns);
    record.left_path = (mav0 / "cam0" / "data" / row.file_name).string();
    // The two cameras are triggered together; a left frame without a right one at the same
    // time is a missing right image (reported by the policy like any other).
    const auto it = right_by_time.find(row.timestamp_ns);
    record.right_path =
        (mav0 / "cam1" / "data" / (it != right_by_time.end() ? it->second : row.file_name))
            .string();
    frames_.push_back(record);
  }
}

FlightReader::PairStatus FlightReader::ReadImagePair(const FrameRecord& record,
                                                     StereoFrame* frame,
                                                     std::string* problem) const {
  const StereoRig& rig = calibration_.rig;
  cv::Mat images[2];
  const std::string* paths[2] = {&record.left_path, &record.right_path};
  const std::string frame_text = " (frame " + std::to_string(record.index) + ")";
  for (int side = 0; side < 2; ++side) {
    if (!fs::is_regular_file(*paths[side])) {
      *problem = "image " + *paths[side] + " is missing" + frame_text;
      return PairStatus::kUnreadable;
    }
    // Colour is kept for the map; a truncated or corrupt file reads as empty.
    images[side] = ReadFlightImage(*paths[side]);
    if (images[side].empty()) {
      *problem = "image " + *paths[side] + " is unreadable or truncated" + frame_text;
      return PairStatus::kUnreadable;
    }
    if (images[side].depth() != CV_8U) {
      *problem = "image " + *paths[side] + ": expected 8 bits per channel" + frame_text;
      return PairStatus::kUnreadable;
    }
  }
  if (images[0].size() != images[1].size()) {
    *problem = "right image " + record.right_path + " is " +
               SizeText(images[1].cols, images[1].rows) + " but the left image is " +
               SizeText(images[0].cols, images[0].rows) + frame_text;
    return PairStatus::kWrongSize;
  }
  if (images[0].cols != rig.width || images[0].rows != rig.height) {
    *problem = "image " + record.left_path + " is " + SizeText(images[0].cols, images[0].rows) +
               " but the calibration (" + calibration_.source + ") expects " +
               SizeText(rig.width, rig.height) + frame_text;
    return PairStatus::kWrongSize;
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
    // Separate outputs: remap reuses an output Mat's buffer when its size matches.
    cv::Mat left_rectified, right_rectified, color_rectified;
    cv::remap(gray[0], left_rectified, calibration_.left_map1, calibration_.left_map2,
              cv::INTER_LINEAR);
    cv::remap(gray[1], right_rectified, calibration_.right_map1, calibration_.right_map2,
              cv::INTER_LINEAR);
    gray[0] = left_rectified;
    gray[1] = right_rectified;
    if (!left_color.empty()) {
      cv::remap(left_color, color_rectified, calibration_.left_map1, calibration_.left_map2,
                cv::INTER_LINEAR);
      left_color = color_rectified;
    }
  }
  frame->index = record.index;
  frame->timestamp_s = record.timestamp_s;
  frame->left_gray = gray[0];
  frame->right_gray = gray[1];
  frame->left_color = left_color;
  return PairStatus::kOk;
}

bool FlightReader::LoadFrame(int i, StereoFrame* frame) {
  if (i < 0 || i >= num_frames()) {
    throw std::out_of_range("FlightReader::LoadFrame: frame " + std::to_string(i) +
                            " outside [0, " + std::to_string(num_frames()) + ")");
  }
  const FrameRecord& record = frames_[i];
  std::string problem;
  if (ReadImagePair(record, frame, &problem) == PairStatus::kOk) return true;
  if (options_.bad_frame_policy == BadInputPolicy::kStrict) {
    ThrowInputError(frame_list_path_, record.line, problem);
  }
  warnings_.push_back({frame_list_path_, record.line, problem + "; frame skipped"});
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

}  // namespace pavemap
