#include "ba/sparse_map_io.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <istream>
#include <ostream>
#include <sstream>
#include <stdexcept>

#include "core/error.h"
#include "io/atomic_write.h"

namespace pavemap {
namespace {

constexpr char kMagic[8] = {'P', 'V', 'M', 'S', 'P', 'A', 'R', 'S'};
constexpr char kTrailer[8] = {'P', 'V', 'M', 'S', 'E', 'N', 'D', '\0'};
constexpr uint32_t kVersion = 2;
// Version 1 differs only in the frames' ground byte, which cannot say "not measured".
constexpr uint32_t kOldestReadVersion = 1;
// The frame record's ground byte.
constexpr uint8_t kGroundInvalid = 0;
constexpr uint8_t kGroundValid = 1;
constexpr uint8_t kGroundNotMeasured = 2;
constexpr size_t kHeaderBytes = 8 + 4 + 3 * 8;
constexpr size_t kRigBytes = 2 * 4 + 5 * 8 + 3 * 8;
constexpr size_t kNormalBytes = 3 * 8;
constexpr size_t kFrameBytes = 4 + 8 + 1 + 4 * 8 + 3 * 8 + 3 * 8 + 8 + 1;
constexpr size_t kLandmarkBytes = 3 * 8 + 1;
constexpr size_t kObservationBytes = 4 + 4 + 3 * 8 + 4 + 1;
// Streaming buffer: large enough that the stream calls cost nothing, small beside the map.
constexpr size_t kBufferBytes = 1 << 20;

// Explicit little-endian encoding, independent of the host's byte order, into a buffer that
// is handed to the stream whenever it fills.
class ByteSink {
 public:
  explicit ByteSink(std::ostream* stream) : stream_(stream) { buffer_.reserve(kBufferBytes); }
  void U8(uint8_t value) {
    buffer_.push_back(static_cast<char>(value));
    if (buffer_.size() >= kBufferBytes) Flush();
  }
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
  void Raw(const char* data, size_t size) {
    for (size_t i = 0; i < size; ++i) U8(static_cast<uint8_t>(data[i]));
  }
  void Flush() {
    stream_->write(buffer_.data(), static_cast<std::streamsize>(buffer_.size()));
    buffer_.clear();
  }

 private:
  std::ostream* stream_;
  std::string buffer_;
};

// Reads a stream of known total size through a buffer; every record is checked for room
// before it is read, so truncation names the record.
class ByteSource {
 public:
  ByteSource(std::istream* stream, uint64_t size, const std::string& path)
      : stream_(stream), size_(size), path_(path) {}

  void Expect(uint64_t size, const std::string& what) const {
    if (size_ - offset_ < size) {
      ThrowInputError(path_, "truncated sparse map: " + what + " needs " + std::to_string(size) +
                                 " bytes at byte offset " + std::to_string(offset_) +
                                 ", but the file has " + std::to_string(size_) + " bytes");
    }
  }
  uint8_t U8() {
    if (position_ == buffer_.size()) Refill();
    ++offset_;
    return static_cast<uint8_t>(buffer_[position_++]);
  }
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
    bool same = true;
    for (size_t i = 0; i < size; ++i) same = (U8() == static_cast<uint8_t>(expected[i])) && same;
    return same;
  }
  // Moves forward without reading (skipped parts of the file).
  void Skip(uint64_t size) {
    const uint64_t buffered = buffer_.size() - position_;
    if (size <= buffered) {
      position_ += size;
    } else {
      stream_->seekg(static_cast<std::streamoff>(size - buffered), std::ios::cur);
      buffer_.clear();
      position_ = 0;
      if (!*stream_) ThrowInputError(path_, "read error while skipping to byte offset " +
                                                std::to_string(offset_ + size));
    }
    offset_ += size;
  }

  [[noreturn]] void Fail(uint64_t offset, const std::string& what) const {
    ThrowInputError(path_, "byte offset " + std::to_string(offset) + ": " + what);
  }
  uint64_t offset() const { return offset_; }
  uint64_t size() const { return size_; }
  uint64_t remaining() const { return size_ - offset_; }
  const std::string& path() const { return path_; }

 private:
  void Refill() {
    const uint64_t left_in_file = size_ - (offset_);
    const size_t want = static_cast<size_t>(std::min<uint64_t>(kBufferBytes, left_in_file));
    buffer_.resize(want);
    stream_->read(buffer_.data(), static_cast<std::streamsize>(want));
    if (want == 0 || static_cast<size_t>(stream_->gcount()) != want) {
      ThrowInputError(path_, "read error at byte offset " + std::to_string(offset_));
    }
    position_ = 0;
  }

  std::istream* stream_;
  uint64_t size_;
  const std::string& path_;
  uint64_t offset_ = 0;
  std::string buffer_;
  size_t position_ = 0;
};

bool AllFinite(const double* values, int count) {
  for (int i = 0; i < count; ++i) {
    if (!std::isfinite(values[i])) return false;
  }
  return true;
}

struct Counts {
  uint64_t frames = 0;
  uint64_t landmarks = 0;
  uint64_t observations = 0;
  uint32_t version = kVersion;  // of the file read (written files have kVersion)
};

// Header through frames, for num_landmarks landmarks to follow.
void WriteMapPrefix(const SparseMap& map, uint64_t num_landmarks, uint64_t num_observations,
                    ByteSink* out) {
  out->Raw(kMagic, sizeof(kMagic));
  out->U32(kVersion);
  out->U64(map.frames.size());
  out->U64(num_landmarks);
  out->U64(num_observations);

  const StereoRig& rig = map.rig;
  out->I32(rig.width);
  out->I32(rig.height);
  out->F64(rig.fx);
  out->F64(rig.fy);
  out->F64(rig.cx);
  out->F64(rig.cy);
  out->F64(rig.baseline_m);
  out->F64s(rig.gps_lever_arm_m.data(), 3);
  out->F64s(map.normal_in_world.data(), 3);

  for (const MapFrame& frame : map.frames) {
    out->I32(frame.frame_index);
    out->F64(frame.timestamp_s);
    out->U8(frame.is_keyframe ? 1 : 0);
    out->F64s(frame.cam_from_world.rotation.coeffs().data(), 4);
    out->F64s(frame.cam_from_world.translation.data(), 3);
    out->F64s(frame.ground.normal_in_cam.data(), 3);
    out->F64(frame.ground.distance_m);
    out->U8(!frame.ground.measured ? kGroundNotMeasured
                                   : frame.ground.valid ? kGroundValid : kGroundInvalid);
  }
}

void WriteLandmark(const MapLandmark& landmark, ByteSink* out) {
  out->F64s(landmark.point_in_world.data(), 3);
  out->U8(landmark.valid ? 1 : 0);
}

// Header through landmarks: everything but the observations and the trailer.
void WriteMapHead(const SparseMap& map, uint64_t num_observations, ByteSink* out) {
  WriteMapPrefix(map, map.landmarks.size(), num_observations, out);
  for (const MapLandmark& landmark : map.landmarks) WriteLandmark(landmark, out);
}

void WriteObservation(const StereoObservation& observation, uint64_t index, const Counts& counts,
                      ByteSink* out) {
  if (observation.frame_id < 0 || static_cast<uint64_t>(observation.frame_id) >= counts.frames ||
      observation.landmark_id < 0 ||
      static_cast<uint64_t>(observation.landmark_id) >= counts.landmarks) {
    throw std::invalid_argument("sparse map: observation " + std::to_string(index) +
                                " refers to frame " + std::to_string(observation.frame_id) +
                                " / landmark " + std::to_string(observation.landmark_id) +
                                ", outside the map");
  }
  out->I32(observation.frame_id);
  out->I32(observation.landmark_id);
  out->F64s(observation.measurement.data(), 3);
  out->I32(observation.octave);
  out->U8(observation.has_right ? 1 : 0);
}

void WriteSparseMapTo(const SparseMap& map, std::ostream* stream) {
  ByteSink out(stream);
  WriteMapHead(map, map.observations.size(), &out);
  const Counts counts{map.frames.size(), map.landmarks.size(), map.observations.size()};
  for (size_t i = 0; i < map.observations.size(); ++i) {
    WriteObservation(map.observations[i], i, counts, &out);
  }
  out.Raw(kTrailer, sizeof(kTrailer));
  out.Flush();
}

// Magic, version, counts, and the file size those counts imply (checked before anything is
// allocated, so a corrupt count cannot ask for terabytes).
Counts ReadHeader(ByteSource* in) {
  in->Expect(kHeaderBytes, "the header");
  if (!in->Matches(kMagic, sizeof(kMagic))) {
    in->Fail(0, "not a pavemap sparse map (expected the magic \"PVMSPARS\")");
  }
  const uint32_t version = in->U32();
  if (version < kOldestReadVersion || version > kVersion) {
    in->Fail(8, "unsupported sparse-map version " + std::to_string(version) + " (this build reads " +
                    std::to_string(kOldestReadVersion) + " to " + std::to_string(kVersion) + ")");
  }
  Counts counts;
  counts.version = version;
  counts.frames = in->U64();
  counts.landmarks = in->U64();
  counts.observations = in->U64();
  const size_t body = kRigBytes + kNormalBytes + sizeof(kTrailer);
  const long double expected = static_cast<long double>(body) +
                               static_cast<long double>(counts.frames) * kFrameBytes +
                               static_cast<long double>(counts.landmarks) * kLandmarkBytes +
                               static_cast<long double>(counts.observations) * kObservationBytes;
  if (expected != static_cast<long double>(in->remaining())) {
    ThrowInputError(in->path(),
                    "sparse map of " + std::to_string(counts.frames) + " frames, " +
                        std::to_string(counts.landmarks) + " landmarks and " +
                        std::to_string(counts.observations) + " observations should have " +
                        std::to_string(static_cast<unsigned long long>(expected) + kHeaderBytes) +
                        " bytes, but the file has " + std::to_string(in->size()) +
                        (expected > in->remaining() ? " (truncated)" : " (trailing data)"));
  }
  if (counts.frames > INT32_MAX || counts.landmarks > INT32_MAX) {
    in->Fail(12, "frame or landmark count exceeds the int32 ids");
  }
  return counts;
}

void ReadRigNormalFrames(const Counts& counts, ByteSource* in, SparseMap* map) {
  StereoRig& rig = map->rig;
  const uint64_t rig_offset = in->offset();
  rig.width = in->I32();
  rig.height = in->I32();
  rig.fx = in->F64();
  rig.fy = in->F64();
  rig.cx = in->F64();
  rig.cy = in->F64();
  rig.baseline_m = in->F64();
  in->F64s(rig.gps_lever_arm_m.data(), 3);
  try {
    rig.Check();
  } catch (const std::exception& error) {
    in->Fail(rig_offset, std::string("invalid stereo rig: ") + error.what());
  }
  const uint64_t normal_offset = in->offset();
  in->F64s(map->normal_in_world.data(), 3);
  if (!AllFinite(map->normal_in_world.data(), 3) || map->normal_in_world.norm() < 1e-9) {
    in->Fail(normal_offset, "normal_in_world must be a finite non-zero vector");
  }

  map->frames.resize(counts.frames);
  for (uint64_t i = 0; i < counts.frames; ++i) {
    const uint64_t offset = in->offset();
    const std::string what = "frame " + std::to_string(i);
    MapFrame& frame = map->frames[i];
    frame.frame_index = in->I32();
    frame.timestamp_s = in->F64();
    frame.is_keyframe = in->Bool(what + " is_keyframe");
    double rotation[4], translation[3], normal[3];
    in->F64s(rotation, 4);
    in->F64s(translation, 3);
    in->F64s(normal, 3);
    frame.ground.distance_m = in->F64();
    const uint8_t ground = in->U8();
    const uint8_t largest = counts.version >= 2 ? kGroundNotMeasured : kGroundValid;
    if (ground > largest) {
      in->Fail(in->offset() - 1, what + " ground must be 0 to " + std::to_string(largest) +
                                     ", got " + std::to_string(ground));
    }
    frame.ground.valid = ground == kGroundValid;
    frame.ground.measured = ground != kGroundNotMeasured;
    const Eigen::Quaterniond quaternion(rotation[3], rotation[0], rotation[1], rotation[2]);
    if (!AllFinite(rotation, 4) || !AllFinite(translation, 3) || !AllFinite(normal, 3) ||
        !std::isfinite(frame.timestamp_s) || !std::isfinite(frame.ground.distance_m)) {
      in->Fail(offset, what + " has non-finite values");
    }
    if (quaternion.norm() < 1e-9) in->Fail(offset, what + " has a zero rotation quaternion");
    frame.cam_from_world = Rigid3d(quaternion, Eigen::Vector3d(translation));
    frame.ground.normal_in_cam = Eigen::Vector3d(normal);
  }
}

void ReadLandmarks(const Counts& counts, ByteSource* in, SparseMap* map) {
  map->landmarks.resize(counts.landmarks);
  for (uint64_t i = 0; i < counts.landmarks; ++i) {
    const uint64_t offset = in->offset();
    MapLandmark& landmark = map->landmarks[i];
    in->F64s(landmark.point_in_world.data(), 3);
    landmark.valid = in->Bool("landmark " + std::to_string(i) + " valid");
    if (!AllFinite(landmark.point_in_world.data(), 3)) {
      in->Fail(offset, "landmark " + std::to_string(i) + " has non-finite coordinates");
    }
  }
}

void ReadObservation(const Counts& counts, uint64_t index, ByteSource* in,
                     StereoObservation* observation) {
  const uint64_t offset = in->offset();
  observation->frame_id = in->I32();
  observation->landmark_id = in->I32();
  in->F64s(observation->measurement.data(), 3);
  observation->octave = in->I32();
  const uint8_t has_right = in->U8();
  // Messages are built only on failure: this runs millions of times.
  const auto what = [&] { return "observation " + std::to_string(index); };
  if (has_right > 1) {
    in->Fail(offset + kObservationBytes - 1,
             what() + " has_right must be 0 or 1, got " + std::to_string(has_right));
  }
  observation->has_right = has_right == 1;
  if (observation->frame_id < 0 || static_cast<uint64_t>(observation->frame_id) >= counts.frames) {
    in->Fail(offset, what() + " refers to frame " + std::to_string(observation->frame_id) +
                         ", expected [0, " + std::to_string(counts.frames) + ")");
  }
  if (observation->landmark_id < 0 ||
      static_cast<uint64_t>(observation->landmark_id) >= counts.landmarks) {
    in->Fail(offset, what() + " refers to landmark " + std::to_string(observation->landmark_id) +
                         ", expected [0, " + std::to_string(counts.landmarks) + ")");
  }
  if (!AllFinite(observation->measurement.data(), observation->has_right ? 3 : 2)) {
    in->Fail(offset, what() + " has a non-finite measurement");
  }
  if (observation->octave < 0 || observation->octave > 31) {
    in->Fail(offset, what() + " has pyramid level " + std::to_string(observation->octave) +
                         ", expected 0..31");
  }
}

void ReadTrailer(ByteSource* in) {
  const uint64_t trailer_offset = in->offset();
  if (!in->Matches(kTrailer, sizeof(kTrailer))) {
    in->Fail(trailer_offset, "missing end marker \"PVMSEND\" (corrupt file)");
  }
}

SparseMap ReadSparseMapFrom(ByteSource* in, SparseMapParts parts, SparseMapFileInfo* info) {
  const Counts counts = ReadHeader(in);
  SparseMapFileInfo local_info;
  if (info == nullptr) info = &local_info;
  info->num_observations = counts.observations;
  info->observations_in_frame_order = true;
  SparseMap map;
  ReadRigNormalFrames(counts, in, &map);
  if (parts == SparseMapParts::kFramesOnly) {
    in->Skip(counts.landmarks * kLandmarkBytes + counts.observations * kObservationBytes);
    ReadTrailer(in);
    return map;
  }
  ReadLandmarks(counts, in, &map);
  if (parts == SparseMapParts::kAll) {
    map.observations.resize(counts.observations);
    int last_frame = -1;
    for (uint64_t i = 0; i < counts.observations; ++i) {
      ReadObservation(counts, i, in, &map.observations[i]);
      if (map.observations[i].frame_id < last_frame) info->observations_in_frame_order = false;
      last_frame = map.observations[i].frame_id;
    }
  } else {
    StereoObservation observation;
    int last_frame = -1;
    for (uint64_t i = 0; i < counts.observations; ++i) {
      ReadObservation(counts, i, in, &observation);
      if (observation.frame_id < last_frame) info->observations_in_frame_order = false;
      last_frame = observation.frame_id;
      if (map.frames[observation.frame_id].is_keyframe) map.observations.push_back(observation);
    }
    map.observations.shrink_to_fit();
  }
  ReadTrailer(in);
  return map;
}

// An open sparse-map file and its size.
struct OpenedFile {
  explicit OpenedFile(const std::string& path) : file(path, std::ios::binary | std::ios::ate) {
    if (!file) ThrowInputError(path, "cannot open the sparse map for reading");
    const std::streamoff end = file.tellg();
    if (end < 0) ThrowInputError(path, "cannot determine the file size");
    size = static_cast<uint64_t>(end);
    file.seekg(0);
  }
  std::ifstream file;
  uint64_t size = 0;
};

}  // namespace

std::string SerializeSparseMap(const SparseMap& map) {
  std::ostringstream stream;
  WriteSparseMapTo(map, &stream);
  return stream.str();
}

SparseMap DeserializeSparseMap(const std::string& bytes, const std::string& path) {
  std::istringstream stream(bytes);
  ByteSource in(&stream, bytes.size(), path);
  return ReadSparseMapFrom(&in, SparseMapParts::kAll, nullptr);
}

void WriteSparseMap(const std::string& path, const SparseMap& map) {
  WriteFileAtomically(path, [&](std::ostream& stream) { WriteSparseMapTo(map, &stream); });
}

SparseMap ReadSparseMap(const std::string& path, SparseMapParts parts, SparseMapFileInfo* info) {
  OpenedFile opened(path);
  ByteSource in(&opened.file, opened.size, path);
  return ReadSparseMapFrom(&in, parts, info);
}

struct SparseMapWriter::Impl {
  Impl(const std::string& path, const Counts& counts)
      : file(path), out(&file.stream()), counts(counts) {}
  AtomicFile file;
  ByteSink out;
  Counts counts;
  uint64_t added = 0;
};

SparseMapWriter::SparseMapWriter(const std::string& path, const SparseMap& map,
                                 uint64_t num_observations)
    : impl_(std::make_unique<Impl>(
          path, Counts{map.frames.size(), map.landmarks.size(), num_observations})) {
  WriteMapHead(map, num_observations, &impl_->out);
}

SparseMapWriter::SparseMapWriter(const std::string& path, const SparseMap& map,
                                 uint64_t num_landmarks,
                                 const std::function<MapLandmark()>& next_landmark,
                                 uint64_t num_observations)
    : impl_(std::make_unique<Impl>(
          path, Counts{map.frames.size(), num_landmarks, num_observations})) {
  WriteMapPrefix(map, num_landmarks, num_observations, &impl_->out);
  for (uint64_t i = 0; i < num_landmarks; ++i) WriteLandmark(next_landmark(), &impl_->out);
}

SparseMapWriter::~SparseMapWriter() = default;

void SparseMapWriter::Add(const StereoObservation& observation) {
  if (impl_->added == impl_->counts.observations) {
    throw std::invalid_argument("SparseMapWriter " + impl_->file.final_path() + ": more than the " +
                                std::to_string(impl_->counts.observations) +
                                " announced observations");
  }
  WriteObservation(observation, impl_->added, impl_->counts, &impl_->out);
  ++impl_->added;
}

void SparseMapWriter::Commit() {
  if (impl_->added != impl_->counts.observations) {
    throw std::invalid_argument("SparseMapWriter " + impl_->file.final_path() + ": " +
                                std::to_string(impl_->added) + " observations added, " +
                                std::to_string(impl_->counts.observations) + " announced");
  }
  impl_->out.Raw(kTrailer, sizeof(kTrailer));
  impl_->out.Flush();
  impl_->file.Commit();
}

struct SparseMapObservationReader::Impl {
  explicit Impl(const std::string& path_in)
      : path(path_in), opened(path), in(&opened.file, opened.size, path) {
    counts = ReadHeader(&in);
    in.Skip(kRigBytes + kNormalBytes + counts.frames * kFrameBytes +
            counts.landmarks * kLandmarkBytes);
  }
  std::string path;
  OpenedFile opened;
  ByteSource in;
  Counts counts;
  uint64_t next = 0;
};

SparseMapObservationReader::SparseMapObservationReader(const std::string& path)
    : impl_(std::make_unique<Impl>(path)) {}

SparseMapObservationReader::~SparseMapObservationReader() = default;

uint64_t SparseMapObservationReader::num_observations() const {
  return impl_->counts.observations;
}

bool SparseMapObservationReader::Read(size_t max_count,
                                      std::vector<StereoObservation>* observations) {
  observations->clear();
  const uint64_t left = impl_->counts.observations - impl_->next;
  if (left == 0) {
    if (impl_->in.remaining() > 0) ReadTrailer(&impl_->in);
    return false;
  }
  observations->resize(static_cast<size_t>(std::min<uint64_t>(left, std::max<size_t>(1, max_count))));
  for (StereoObservation& observation : *observations) {
    ReadObservation(impl_->counts, impl_->next++, &impl_->in, &observation);
  }
  return true;
}

}  // namespace pavemap
