#pragma once

// The sparse-map file (`map.bin` in a stage's output directory): written by the VO, read and
// rewritten by `pavemap ba`, read by fusion. Binary, little-endian, fixed-size records, so it
// is fast to read and its layout is fully specified here (also in docs/ba.md):
//
//   header   char[8] magic "PVMSPARS", uint32 version (= 2; 1 is read too),
//            uint64 num_frames, uint64 num_landmarks, uint64 num_observations
//   rig      int32 width, int32 height, f64 fx, fy, cx, cy, baseline_m, f64[3] gps_lever_arm_m
//   normal   f64[3] normal_in_world (n_w)
//   frames   num_frames × { int32 frame_index, f64 timestamp_s, uint8 is_keyframe,
//                           f64[4] cam_from_world rotation [x y z w], f64[3] translation,
//                           f64[3] ground normal_in_cam, f64 ground distance_m,
//                           uint8 ground (0 invalid, 1 valid, 2 not measured:
//                           FrameGroundNormal::measured; version 1 has 0 and 1) }  (102 bytes)
//   landmarks num_landmarks × { f64[3] point_in_world, uint8 valid }              (25 bytes)
//   observations num_observations × { int32 frame_id, int32 landmark_id,
//                           f64[3] measurement (u_left, v, u_right), int32 octave,
//                           uint8 has_right }                                     (37 bytes)
//   trailer  char[8] "PVMSEND\0"
//
// f64 is an IEEE-754 double, all integers little-endian. Reading validates everything it can:
// magic, version, sizes (a truncated or over-long file is an error naming the byte offset and
// the record), observation ids in range, finite values, non-zero quaternions.
//
// Observations are a flight's largest part (millions on a long flight), so nothing here holds
// the whole file in memory: writing streams through a small buffer (SparseMapWriter), reading
// streams from the file and can skip parts (SparseMapParts), and SparseMapObservationReader
// walks the observations a chunk at a time.

#include <cstdint>
#include <fstream>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "ba/sparse_map.h"

namespace pavemap {

inline constexpr char kSparseMapFileName[] = "map.bin";

// Writes atomically (io's AtomicFile). Throws std::runtime_error naming the path on I/O
// failure, std::invalid_argument when an observation's ids are out of range.
void WriteSparseMap(const std::string& path, const SparseMap& map);

// What ReadSparseMap loads. The file's size is always checked against its counts; the parts
// that are read are validated record by record, skipped parts are not read at all.
enum class SparseMapParts {
  kAll,
  // Landmarks and the observations made by keyframes (what the full BA's keyframe solve
  // needs; the other frames' observations are streamed with SparseMapObservationReader).
  kKeyframeObservations,
  // Rig, n_w and frames only (poses for fusion): no landmarks, no observations.
  kFramesOnly,
};

// What ReadSparseMap saw of the file beyond what it loaded.
struct SparseMapFileInfo {
  uint64_t num_observations = 0;  // in the file
  // The observations' frame ids never decrease (as the VO writes them), so they can be
  // streamed frame by frame. Only known when observations were read (not kFramesOnly).
  bool observations_in_frame_order = true;
};

// Throws InputError naming the path, the byte offset and what was expected.
SparseMap ReadSparseMap(const std::string& path, SparseMapParts parts = SparseMapParts::kAll,
                        SparseMapFileInfo* info = nullptr);

// The same, on bytes in memory; `path` only names the source in error messages.
std::string SerializeSparseMap(const SparseMap& map);
SparseMap DeserializeSparseMap(const std::string& bytes, const std::string& path);

// Writes a sparse-map file record by record: everything of `map` except its observations
// (ignored) at construction, then exactly `num_observations` Add calls, then Commit. Memory is
// a 1 MiB buffer whatever the map's size; the bytes equal WriteSparseMap's for the same map.
class SparseMapWriter {
 public:
  SparseMapWriter(const std::string& path, const SparseMap& map, uint64_t num_observations);
  // The same file, with the landmarks supplied in order by next_landmark(), called
  // num_landmarks times here (map.landmarks is ignored): the caller need not hold them all.
  SparseMapWriter(const std::string& path, const SparseMap& map, uint64_t num_landmarks,
                  const std::function<MapLandmark()>& next_landmark, uint64_t num_observations);
  ~SparseMapWriter();
  SparseMapWriter(const SparseMapWriter&) = delete;
  SparseMapWriter& operator=(const SparseMapWriter&) = delete;

  // Throws std::invalid_argument when the ids are outside the map or there are more
  // observations than announced.
  void Add(const StereoObservation& observation);
  // Writes the trailer and renames the file into place. Throws std::invalid_argument when
  // fewer observations were added than announced, std::runtime_error on I/O failure.
  void Commit();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// Reads the observations of a sparse-map file in file order, a chunk at a time, validated as
// ReadSparseMap validates them (the header and the file size are checked on opening).
class SparseMapObservationReader {
 public:
  // Throws InputError as ReadSparseMap does.
  explicit SparseMapObservationReader(const std::string& path);
  ~SparseMapObservationReader();
  SparseMapObservationReader(const SparseMapObservationReader&) = delete;
  SparseMapObservationReader& operator=(const SparseMapObservationReader&) = delete;

  uint64_t num_observations() const;
  // Replaces *observations with the next (up to) max_count observations; false, with
  // *observations empty, when none are left (the trailer is checked then).
  bool Read(size_t max_count, std::vector<StereoObservation>* observations);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace pavemap
