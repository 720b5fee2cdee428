#include "stereo/stereo_io.h"

#include <cmath>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <sstream>

#include "core/error.h"
#include "io/atomic_write.h"
#include "io/csv.h"

namespace pavemap {
namespace {

// The little-endian host is checked once: .npy files declare '<f4'.
bool HostIsLittleEndian() {
  const uint16_t probe = 1;
  uint8_t first = 0;
  std::memcpy(&first, &probe, 1);
  return first == 1;
}

std::string Sanitize(std::string text) {
  for (char& c : text) {
    if (c == ',' || c == '\n' || c == '\r' || c == '"') c = ';';
  }
  return text;
}

}  // namespace

void WriteDisparityPng(const std::string& path, const cv::Mat& disparity) {
  CV_Assert(disparity.type() == CV_32FC1);
  cv::Mat scaled(disparity.size(), CV_16UC1);
  for (int v = 0; v < disparity.rows; ++v) {
    const float* d = disparity.ptr<float>(v);
    uint16_t* out = scaled.ptr<uint16_t>(v);
    for (int u = 0; u < disparity.cols; ++u) {
      const double value = d[u] > 0.0f ? std::round(256.0 * d[u]) : 0.0;
      out[u] = static_cast<uint16_t>(std::min(65535.0, std::max(0.0, value)));
    }
  }
  AtomicFile file(path);
  if (!cv::imwrite(file.temp_path(), scaled)) {
    throw std::runtime_error(path + ": could not write the disparity PNG");
  }
  file.Commit();
}

cv::Mat ReadDisparityPng(const std::string& path) {
  const cv::Mat scaled = cv::imread(path, cv::IMREAD_UNCHANGED);
  if (scaled.empty()) ThrowInputError(path, "missing or unreadable disparity PNG");
  if (scaled.type() != CV_16UC1) {
    ThrowInputError(path, "expected a 16-bit single-channel PNG (disparity x 256)");
  }
  cv::Mat disparity;
  scaled.convertTo(disparity, CV_32F, 1.0 / 256.0);
  return disparity;
}

void WriteNormalMapNpy(const std::string& path, const cv::Mat& normals) {
  CV_Assert(normals.type() == CV_32FC3 && HostIsLittleEndian());
  std::string header = "{'descr': '<f4', 'fortran_order': False, 'shape': (" +
                       std::to_string(normals.rows) + ", " + std::to_string(normals.cols) +
                       ", 3), }";
  // Magic (6) + version (2) + length (2) + header + '\n' is padded to a multiple of 64.
  const size_t unpadded = 10 + header.size() + 1;
  header.append((64 - unpadded % 64) % 64, ' ');
  header.push_back('\n');
  WriteFileAtomically(path, [&](std::ostream& out) {
    out.write("\x93NUMPY\x01\x00", 8);
    const uint16_t length = static_cast<uint16_t>(header.size());
    out.write(reinterpret_cast<const char*>(&length), 2);
    out.write(header.data(), header.size());
    for (int v = 0; v < normals.rows; ++v) {
      out.write(reinterpret_cast<const char*>(normals.ptr<float>(v)),
                static_cast<std::streamsize>(normals.cols * 3 * sizeof(float)));
    }
  });
}

cv::Mat ReadNormalMapNpy(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) ThrowInputError(path, "missing or unreadable normal map");
  char magic[8];
  uint16_t length = 0;
  if (!in.read(magic, 8) || std::memcmp(magic, "\x93NUMPY\x01\x00", 8) != 0 ||
      !in.read(reinterpret_cast<char*>(&length), 2)) {
    ThrowInputError(path, "not a version 1.0 .npy file");
  }
  std::string header(length, '\0');
  if (!in.read(&header[0], length)) ThrowInputError(path, "truncated .npy header");
  if (header.find("'<f4'") == std::string::npos ||
      header.find("'fortran_order': False") == std::string::npos) {
    ThrowInputError(path, "expected little-endian float32 in C order");
  }
  int rows = 0, cols = 0, channels = 0;
  const size_t shape = header.find("'shape': (");
  if (shape == std::string::npos ||
      std::sscanf(header.c_str() + shape, "'shape': (%d, %d, %d)", &rows, &cols, &channels) != 3 ||
      rows <= 0 || cols <= 0 || channels != 3) {
    ThrowInputError(path, "expected shape (rows, cols, 3)");
  }
  cv::Mat normals(rows, cols, CV_32FC3);
  for (int v = 0; v < rows; ++v) {
    if (!in.read(reinterpret_cast<char*>(normals.ptr<float>(v)),
                 static_cast<std::streamsize>(cols * 3 * sizeof(float)))) {
      ThrowInputError(path, "truncated data at row " + std::to_string(v));
    }
  }
  return normals;
}

cv::Mat NormalMapToColor(const cv::Mat& normals) {
  CV_Assert(normals.type() == CV_32FC3);
  cv::Mat color(normals.size(), CV_8UC3, cv::Scalar::all(0));
  for (int v = 0; v < normals.rows; ++v) {
    const cv::Vec3f* n = normals.ptr<cv::Vec3f>(v);
    cv::Vec3b* out = color.ptr<cv::Vec3b>(v);
    for (int u = 0; u < normals.cols; ++u) {
      if (n[u][0] == 0.0f && n[u][1] == 0.0f && n[u][2] == 0.0f) continue;
      const auto to_byte = [](float x) {
        return cv::saturate_cast<uint8_t>(127.5f * (1.0f + x));
      };
      out[u] = cv::Vec3b(to_byte(-n[u][2]), to_byte(-n[u][1]), to_byte(n[u][0]));  // B, G, R
    }
  }
  return color;
}

void WritePlanesCsv(const std::string& path, const std::vector<PlaneRecord>& records) {
  std::ostringstream out;
  out.precision(9);
  out << "frame,timestamp_s,nx,ny,nz,d,inlier_ratio,rms_m,valid,reason\n";
  for (const PlaneRecord& r : records) {
    const GroundPlane& p = r.plane;
    out << r.frame << ',' << std::fixed;
    out.precision(6);
    out << r.timestamp_s << ',';
    out.unsetf(std::ios::floatfield);
    out.precision(9);
    out << p.normal_in_cam.x() << ',' << p.normal_in_cam.y() << ',' << p.normal_in_cam.z() << ','
        << p.distance_m << ',' << p.inlier_ratio << ',' << p.rms_m << ',' << (p.valid ? 1 : 0)
        << ',' << Sanitize(p.invalid_reason) << '\n';
  }
  WriteFileAtomically(path, out.str());
}

std::vector<PlaneRecord> ReadPlanesCsv(const std::string& path) {
  const CsvTable table = ReadCsv(path);
  table.RequireColumns({"frame", "timestamp_s", "nx", "ny", "nz", "d", "inlier_ratio", "rms_m",
                        "valid"});
  std::vector<PlaneRecord> records;
  for (int row = 0; row < table.num_rows(); ++row) {
    PlaneRecord r;
    const double frame = table.GetDouble(row, "frame");
    if (frame < 0 || frame != std::floor(frame)) {
      ThrowInputError(path, table.line(row), "column 'frame': expected a non-negative integer");
    }
    r.frame = static_cast<int>(frame);
    r.timestamp_s = table.GetDouble(row, "timestamp_s");
    r.plane.normal_in_cam = Eigen::Vector3d(table.GetDouble(row, "nx"), table.GetDouble(row, "ny"),
                                            table.GetDouble(row, "nz"));
    r.plane.distance_m = table.GetDouble(row, "d");
    r.plane.inlier_ratio = table.GetDouble(row, "inlier_ratio");
    r.plane.rms_m = table.GetDouble(row, "rms_m");
    const double valid = table.GetDouble(row, "valid");
    if (valid != 0.0 && valid != 1.0) {
      ThrowInputError(path, table.line(row), "column 'valid': expected 0 or 1");
    }
    r.plane.valid = valid == 1.0;
    if (table.HasColumn("reason")) r.plane.invalid_reason = table.GetString(row, "reason");
    if (r.plane.valid && std::abs(r.plane.normal_in_cam.norm() - 1.0) > 1e-3) {
      ThrowInputError(path, table.line(row), "columns nx,ny,nz: expected a unit normal");
    }
    records.push_back(r);
  }
  return records;
}

}  // namespace pavemap
