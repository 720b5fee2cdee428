#include "ba/sparse_map_io.h"

#include <cmath>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <iterator>
#include <sstream>
#include <stdexcept>

#include "core/error.h"
#include "io/atomic_write.h"

namespace pavemap {
namespace {

constexpr char kMagic[8] = {'P', 'V', 'M', 'S', 'P', 'A', 'R', 'S'};
constexpr char kTrailer[8] = {'P', 'V', 'M', 'S', 'E', 'N', 'D', '\0'};
constexpr uint32_t kVersion = 1;
constexpr size_t kHeaderBytes = 8 + 4 + 3 * 8;
constexpr size_t kRigBytes = 2 * 4 + 5 * 8 + 3 * 8;
constexpr size_t kNormalBytes = 3 * 8;
constexpr size_t kFrameBytes = 4 + 8 + 1 + 4 * 8 + 3 * 8 + 3 * 8 + 8 + 1;
constexpr size_t kLandmarkBytes = 3 * 8 + 1;
constexpr size_t kObservationBytes = 4 + 4 + 3 * 8 + 4 + 1;

// Explicit little-endian encoding, independent of the host's byte order.
class Writer {
 public:
  explicit Writer(size_t reserve) { bytes_.reserve(reserve); }
  void U8(uint8_t value) { bytes_.push_back(static_cast<char>(value)); }
  void U32(uint32_t value) {
    for (int i = 0; i < 4; ++i) U8(static_cast<uint8_t>(value >> (8 * i)));
  }
  void U64(uint64_t value) {
    for (int i = 0; i < 8; ++i) U8(static_cast<uint8_t>(value >> (8 * i)));
  }
  void I32(int32_t value) { U32(static_cast<uint32_t>(value)); }
  void F64(double value) {
    uint64_t bits;
    std::memcpy(&bits, &value, sizeof(bits));
    U64(bits);
  }
  void F64s(const double* values, int count) {
    for (int i = 0; i < count; ++i) F64(values[i]);
  }
  void Raw(const char* data, size_t size) { bytes_.append(data, size); }
  std::string Take() { return std::move(bytes_); }

 private:
  std::string bytes_;
};

class Reader {
 public:
  Reader(const std::string& bytes, const std::string& path) : bytes_(bytes), path_(path) {}

  // Every record is checked for room before it is read, so truncation names the record.
  void Expect(size_t size, const std::string& what) const {
    if (bytes_.size() - offset_ < size) {
      ThrowInputError(path_, "truncated sparse map: " + what + " needs " + std::to_string(size) +
                                 " bytes at byte offset " + std::to_string(offset_) +
                                 ", but the file has " + std::to_string(bytes_.size()) +
                                 " bytes");
    }
  }
  uint8_t U8() { return static_cast<uint8_t>(bytes_[offset_++]); }
  uint32_t U32() {
    uint32_t value = 0;
    for (int i = 0; i < 4; ++i) value |= static_cast<uint32_t>(U8()) << (8 * i);
    return value;
  }
  uint64_t U64() {
    uint64_t value = 0;
    for (int i = 0; i < 8; ++i) value |= static_cast<uint64_t>(U8()) << (8 * i);
    return value;
  }
  int32_t I32() { return static_cast<int32_t>(U32()); }
  double F64() {
    const uint64_t bits = U64();
    double value;
    std::memcpy(&value, &bits, sizeof(value));
    return value;
  }
  void F64s(double* values, int count) {
    for (int i = 0; i < count; ++i) values[i] = F64();
  }
  bool Bool(const std::string& what) {
    const uint8_t value = U8();
    if (value > 1) Fail(offset_ - 1, what + " must be 0 or 1, got " + std::to_string(value));
    return value == 1;
  }
  bool Matches(const char* expected, size_t size) {
    const bool same = bytes_.compare(offset_, size, expected, size) == 0;
    offset_ += size;
    return same;
  }

  [[noreturn]] void Fail(size_t offset, const std::string& what) const {
    ThrowInputError(path_, "byte offset " + std::to_string(offset) + ": " + what);
  }
  size_t offset() const { return offset_; }
  size_t remaining() const { return bytes_.size() - offset_; }

 private:
  const std::string& bytes_;
  const std::string& path_;
  size_t offset_ = 0;
};

bool AllFinite(const double* values, int count) {
  for (int i = 0; i < count; ++i) {
    if (!std::isfinite(values[i])) return false;
  }
  return true;
}

}  // namespace

std::string SerializeSparseMap(const SparseMap& map) {
  const size_t num_frames = map.frames.size();
  const size_t num_landmarks = map.landmarks.size();
  const size_t num_observations = map.observations.size();
  Writer out(kHeaderBytes + kRigBytes + kNormalBytes + num_frames * kFrameBytes +
             num_landmarks * kLandmarkBytes + num_observations * kObservationBytes + 8);
  out.Raw(kMagic, sizeof(kMagic));
  out.U32(kVersion);
  out.U64(num_frames);
  out.U64(num_landmarks);
  out.U64(num_observations);

  const StereoRig& rig = map.rig;
  out.I32(rig.width);
  out.I32(rig.height);
  out.F64(rig.fx);
  out.F64(rig.fy);
  out.F64(rig.cx);
  out.F64(rig.cy);
  out.F64(rig.baseline_m);
  out.F64s(rig.gps_lever_arm_m.data(), 3);
  out.F64s(map.normal_in_world.data(), 3);

  for (const MapFrame& frame : map.frames) {
    out.I32(frame.frame_index);
    out.F64(frame.timestamp_s);
    out.U8(frame.is_keyframe ? 1 : 0);
    out.F64s(frame.cam_from_world.rotation.coeffs().data(), 4);
    out.F64s(frame.cam_from_world.translation.data(), 3);
    out.F64s(frame.ground.normal_in_cam.data(), 3);
    out.F64(frame.ground.distance_m);
    out.U8(frame.ground.valid ? 1 : 0);
  }
  for (const MapLandmark& landmark : map.landmarks) {
    out.F64s(landmark.point_in_world.data(), 3);
    out.U8(landmark.valid ? 1 : 0);
  }
  for (size_t i = 0; i < num_observations; ++i) {
    const StereoObservation& observation = map.observations[i];
    if (observation.frame_id < 0 || static_cast<size_t>(observation.frame_id) >= num_frames ||
        observation.landmark_id < 0 ||
        static_cast<size_t>(observation.landmark_id) >= num_landmarks) {
      throw std::invalid_argument("SerializeSparseMap: observation " + std::to_string(i) +
                                  " refers to frame " + std::to_string(observation.frame_id) +
                                  " / landmark " + std::to_string(observation.landmark_id) +
                                  ", outside the map");
    }
    out.I32(observation.frame_id);
    out.I32(observation.landmark_id);
    out.F64s(observation.measurement.data(), 3);
    out.I32(observation.octave);
    out.U8(observation.has_right ? 1 : 0);
  }
  out.Raw(kTrailer, sizeof(kTrailer));
  return out.Take();
}

SparseMap DeserializeSparseMap(const std::string& bytes, const std::string& path) {
  Reader in(bytes, path);
  in.Expect(kHeaderBytes, "the header");
  if (!in.Matches(kMagic, sizeof(kMagic))) {
    in.Fail(0, "not a pavemap sparse map (expected the magic \"PVMSPARS\")");
  }
  const uint32_t version = in.U32();
  if (version != kVersion) {
    in.Fail(8, "unsupported sparse-map version " + std::to_string(version) + " (this build reads " +
                   std::to_string(kVersion) + ")");
  }
  const uint64_t num_frames = in.U64();
  const uint64_t num_landmarks = in.U64();
  const uint64_t num_observations = in.U64();
  // Check the total size before allocating, so a corrupt count cannot ask for terabytes.
  const size_t body = kRigBytes + kNormalBytes + sizeof(kTrailer);
  const long double expected = static_cast<long double>(body) +
                               static_cast<long double>(num_frames) * kFrameBytes +
                               static_cast<long double>(num_landmarks) * kLandmarkBytes +
                               static_cast<long double>(num_observations) * kObservationBytes;
  if (expected != static_cast<long double>(in.remaining())) {
    ThrowInputError(path, "sparse map of " + std::to_string(num_frames) + " frames, " +
                              std::to_string(num_landmarks) + " landmarks and " +
                              std::to_string(num_observations) + " observations should have " +
                              std::to_string(static_cast<unsigned long long>(expected) +
                                             kHeaderBytes) +
                              " bytes, but the file has " + std::to_string(bytes.size()) +
                              (expected > in.remaining() ? " (truncated)" : " (trailing data)"));
  }
  if (num_frames > INT32_MAX || num_landmarks > INT32_MAX) {
    in.Fail(12, "frame or landmark count exceeds the int32 ids");
  }

  SparseMap map;
  StereoRig& rig = map.rig;
  const size_t rig_offset = in.offset();
  rig.width = in.I32();
  rig.height = in.I32();
  rig.fx = in.F64();
  rig.fy = in.F64();
  rig.cx = in.F64();
  rig.cy = in.F64();
  rig.baseline_m = in.F64();
  in.F64s(rig.gps_lever_arm_m.data(), 3);
  try {
    rig.Check();
  } catch (const std::exception& error) {
    in.Fail(rig_offset, std::string("invalid stereo rig: ") + error.what());
  }
  const size_t normal_offset = in.offset();
  in.F64s(map.normal_in_world.data(), 3);
  if (!AllFinite(map.normal_in_world.data(), 3) || map.normal_in_world.norm() < 1e-9) {
    in.Fail(normal_offset, "normal_in_world must be a finite non-zero vector");
  }

  map.frames.resize(num_frames);
  for (uint64_t i = 0; i < num_frames; ++i) {
    const size_t offset = in.offset();
    const std::string what = "frame " + std::to_string(i);
    MapFrame& frame = map.frames[i];
    frame.frame_index = in.I32();
    frame.timestamp_s = in.F64();
    frame.is_keyframe = in.Bool(what + " is_keyframe");
    double rotation[4], translation[3], normal[3];
    in.F64s(rotation, 4);
    in.F64s(translation, 3);
    in.F64s(normal, 3);
    frame.ground.distance_m = in.F64();
    frame.ground.valid = in.Bool(what + " ground valid");
    const Eigen::Quaterniond quaternion(rotation[3], rotation[0], rotation[1], rotation[2]);
    if (!AllFinite(rotation, 4) || !AllFinite(translation, 3) || !AllFinite(normal, 3) ||
        !std::isfinite(frame.timestamp_s) || !std::isfinite(frame.ground.distance_m)) {
      in.Fail(offset, what + " has non-finite values");
    }
    if (quaternion.norm() < 1e-9) in.Fail(offset, what + " has a zero rotation quaternion");
    frame.cam_from_world = Rigid3d(quaternion, Eigen::Vector3d(translation));
    frame.ground.normal_in_cam = Eigen::Vector3d(normal);
  }
  map.landmarks.resize(num_landmarks);
  for (uint64_t i = 0; i < num_landmarks; ++i) {
    const size_t offset = in.offset();
    MapLandmark& landmark = map.landmarks[i];
    in.F64s(landmark.point_in_world.data(), 3);
    landmark.valid = in.Bool("landmark " + std::to_string(i) + " valid");
    if (!AllFinite(landmark.point_in_world.data(), 3)) {
      in.Fail(offset, "landmark " + std::to_string(i) + " has non-finite coordinates");
    }
  }
  map.observations.resize(num_observations);
  for (uint64_t i = 0; i < num_observations; ++i) {
    const size_t offset = in.offset();
    const std::string what = "observation " + std::to_string(i);
    StereoObservation& observation = map.observations[i];
    observation.frame_id = in.I32();
    observation.landmark_id = in.I32();
    in.F64s(observation.measurement.data(), 3);
    observation.octave = in.I32();
    observation.has_right = in.Bool(what + " has_right");
    if (observation.frame_id < 0 || static_cast<uint64_t>(observation.frame_id) >= num_frames) {
      in.Fail(offset, what + " refers to frame " + std::to_string(observation.frame_id) +
                          ", expected [0, " + std::to_string(num_frames) + ")");
    }
    if (observation.landmark_id < 0 ||
        static_cast<uint64_t>(observation.landmark_id) >= num_landmarks) {
      in.Fail(offset, what + " refers to landmark " + std::to_string(observation.landmark_id) +
                          ", expected [0, " + std::to_string(num_landmarks) + ")");
    }
    if (!AllFinite(observation.measurement.data(), observation.has_right ? 3 : 2)) {
      in.Fail(offset, what + " has a non-finite measurement");
    }
    if (observation.octave < 0 || observation.octave > 31) {
      in.Fail(offset, what + " has pyramid level " + std::to_string(observation.octave) +
                          ", expected 0..31");
    }
  }
  const size_t trailer_offset = in.offset();
  if (!in.Matches(kTrailer, sizeof(kTrailer))) {
    in.Fail(trailer_offset, "missing end marker \"PVMSEND\" (corrupt file)");
  }
  return map;
}

void WriteSparseMap(const std::string& path, const SparseMap& map) {
  const std::string bytes = SerializeSparseMap(map);
  WriteFileAtomically(path, bytes);
}

SparseMap ReadSparseMap(const std::string& path) {
  std::ifstream file(path, std::ios::binary);
  if (!file) ThrowInputError(path, "cannot open the sparse map for reading");
  std::ostringstream contents;
  contents << file.rdbuf();
  if (file.bad()) ThrowInputError(path, "read error");
  return DeserializeSparseMap(contents.str(), path);
}

}  // namespace pavemap
