#include "mapping/ply_map.h"

#include <algorithm>
#include <cstdio>
#include <cstring>
#include <iomanip>
#include <sstream>
#include <stdexcept>

#include "core/error.h"
#include "io/atomic_write.h"

namespace pavemap {
namespace {

// x y z double, red green blue uchar, nx ny nz + three scalars float: 24 + 3 + 24 = 51.
constexpr size_t kVertexBytes = 3 * sizeof(double) + 3 + 6 * sizeof(float);

const char* const kProperties[] = {
    "property double x",        "property double y",
    "property double z",        "property uchar red",
    "property uchar green",     "property uchar blue",
    "property float nx",        "property float ny",
    "property float nz",        "property float scalar_height",
    "property float scalar_confidence", "property float scalar_observations",
};

bool HostIsLittleEndian() {
  const std::uint16_t probe = 1;
  std::uint8_t first;
  std::memcpy(&first, &probe, 1);
  return first == 1;
}

// PLY is little-endian here; on a big-endian host the bytes are swapped on the way.
template <typename T>
void Put(const T& value, char** cursor) {
  std::memcpy(*cursor, &value, sizeof(T));
  if (!HostIsLittleEndian()) std::reverse(*cursor, *cursor + sizeof(T));
  *cursor += sizeof(T);
}

template <typename T>
T Get(const char** cursor) {
  char bytes[sizeof(T)];
  std::memcpy(bytes, *cursor, sizeof(T));
  if (!HostIsLittleEndian()) std::reverse(bytes, bytes + sizeof(T));
  *cursor += sizeof(T);
  T value;
  std::memcpy(&value, bytes, sizeof(T));
  return value;
}

void EncodePoints(const std::vector<MapPoint>& points, std::string* buffer) {
  buffer->resize(points.size() * kVertexBytes);
  char* cursor = buffer->data();
  for (const MapPoint& point : points) {
    for (int i = 0; i < 3; ++i) Put(point.position_in_map[i], &cursor);
    Put(point.red, &cursor);
    Put(point.green, &cursor);
    Put(point.blue, &cursor);
    for (int i = 0; i < 3; ++i) Put(point.normal_in_map[i], &cursor);
    Put(point.height_m, &cursor);
    Put(point.confidence, &cursor);
    Put(static_cast<float>(point.observations), &cursor);
  }
}

std::string Header(long num_points, const MapGeoreference& georeference) {
  std::ostringstream header;
  header << std::setprecision(12);
  header << "ply\nformat binary_little_endian 1.0\n";
  header << "comment pavemap dense pavement map\n";
  if (georeference.georeferenced) {
    header << "comment frame: ENU\n";
    header << "comment crs: local east-north-up tangent plane about the origin below, WGS84 "
              "ellipsoid (GeographicLib LocalCartesian)\n";
    header << "comment enu_origin_latitude_deg: " << georeference.origin.latitude_deg << "\n";
    header << "comment enu_origin_longitude_deg: " << georeference.origin.longitude_deg << "\n";
    header << "comment enu_origin_altitude_m: " << georeference.origin.altitude_m << "\n";
  } else {
    header << "comment frame: odometry\n";
    header << "comment crs: none; odometry world frame = first left-camera frame (x right, "
              "y down, z forward)\n";
  }
  header << "comment units: x y z metres; nx ny nz unit normal pointing up; scalar_height "
            "metres above the locally fitted road surface (negative below: potholes); "
            "scalar_confidence 0..1; scalar_observations number of keyframes\n";
  header << "element vertex " << num_points << "\n";
  for (const char* property : kProperties) header << property << "\n";
  header << "end_header\n";
  return header.str();
}

}  // namespace

PlyMapWriter::PlyMapWriter(std::string path, MapGeoreference georeference)
    : path_(std::move(path)),
      staging_path_(path_ + ".points.partial"),
      georeference_(georeference) {
  staging_.open(staging_path_, std::ios::binary | std::ios::trunc);
  if (!staging_) throw std::runtime_error(staging_path_ + ": cannot open for writing");
}

PlyMapWriter::~PlyMapWriter() {
  if (staging_.is_open()) staging_.close();
  std::remove(staging_path_.c_str());
}

void PlyMapWriter::Consume(const std::vector<MapPoint>& points) {
  if (committed_) throw std::logic_error("PlyMapWriter::Consume after Commit");
  std::string buffer;
  EncodePoints(points, &buffer);
  staging_.write(buffer.data(), static_cast<std::streamsize>(buffer.size()));
  if (!staging_) throw std::runtime_error(staging_path_ + ": write failed (disk full?)");
  num_points_ += static_cast<long>(points.size());
}

void PlyMapWriter::Commit() {
  if (committed_) return;
  staging_.close();
  if (!staging_) throw std::runtime_error(staging_path_ + ": write failed (disk full?)");
  std::ifstream body(staging_path_, std::ios::binary);
  if (!body) throw std::runtime_error(staging_path_ + ": cannot reopen the staged points");
  AtomicFile file(path_);
  file.stream() << Header(num_points_, georeference_);
  file.stream() << body.rdbuf();
  file.Commit();
  committed_ = true;
  body.close();
  std::remove(staging_path_.c_str());
}

void WritePlyMap(const std::string& path, const std::vector<MapPoint>& points,
                 const MapGeoreference& georeference) {
  std::string buffer;
  EncodePoints(points, &buffer);
  WriteFileAtomically(path, Header(static_cast<long>(points.size()), georeference) + buffer);
}

std::vector<MapPoint> ReadPlyMap(const std::string& path, std::vector<std::string>* comments) {
  std::ifstream in(path, std::ios::binary);
  if (!in) ThrowInputError(path, "cannot open the PLY map");
  std::string line;
  int line_number = 0;
  long num_vertices = -1;
  std::vector<std::string> properties;
  auto next_line = [&]() {
    if (!std::getline(in, line)) ThrowInputError(path, line_number, "truncated PLY header");
    ++line_number;
  };
  next_line();
  if (line != "ply") ThrowInputError(path, 1, "expected 'ply'");
  next_line();
  if (line != "format binary_little_endian 1.0") {
    ThrowInputError(path, 2, "expected 'format binary_little_endian 1.0', got '" + line + "'");
  }
  while (true) {
    next_line();
    if (line == "end_header") break;
    if (line.rfind("comment ", 0) == 0) {
      if (comments) comments->push_back(line.substr(8));
    } else if (line.rfind("element vertex ", 0) == 0) {
      num_vertices = std::stol(line.substr(15));
    } else if (line.rfind("property ", 0) == 0) {
      properties.push_back(line);
    } else {
      ThrowInputError(path, line_number, "unexpected header line '" + line + "'");
    }
  }
  const size_t expected = sizeof(kProperties) / sizeof(kProperties[0]);
  if (num_vertices < 0 || properties.size() != expected) {
    ThrowInputError(path, line_number, "expected 'element vertex N' with the 12 pavemap properties");
  }
  for (size_t i = 0; i < expected; ++i) {
    if (properties[i] != kProperties[i]) {
      ThrowInputError(path, "property " + std::to_string(i + 1) + ": expected '" +
                                kProperties[i] + "', got '" + properties[i] + "'");
    }
  }
  std::string body(static_cast<size_t>(num_vertices) * kVertexBytes, '\0');
  in.read(body.data(), static_cast<std::streamsize>(body.size()));
  if (in.gcount() != static_cast<std::streamsize>(body.size())) {
    ThrowInputError(path, "truncated: expected " + std::to_string(num_vertices) + " vertices");
  }
  std::vector<MapPoint> points(num_vertices);
  const char* cursor = body.data();
  for (MapPoint& point : points) {
    for (int i = 0; i < 3; ++i) point.position_in_map[i] = Get<double>(&cursor);
    point.red = Get<std::uint8_t>(&cursor);
    point.green = Get<std::uint8_t>(&cursor);
    point.blue = Get<std::uint8_t>(&cursor);
    for (int i = 0; i < 3; ++i) point.normal_in_map[i] = Get<float>(&cursor);
    point.height_m = Get<float>(&cursor);
    point.confidence = Get<float>(&cursor);
    point.observations = static_cast<int>(Get<float>(&cursor));
  }
  return points;
}

}  // namespace pavemap
