#pragma once

// The sparse-map file (`map.bin` in a stage's output directory): written by the VO, read and
// rewritten by `pavemap ba`, read by fusion. Binary, little-endian, fixed-size records, so it
// is fast to read and its layout is fully specified here (also in docs/ba.md):
//
//   header   char[8] magic "PVMSPARS", uint32 version (= 1),
//            uint64 num_frames, uint64 num_landmarks, uint64 num_observations
//   rig      int32 width, int32 height, f64 fx, fy, cx, cy, baseline_m, f64[3] gps_lever_arm_m
//   normal   f64[3] normal_in_world (n_w)
//   frames   num_frames × { int32 frame_index, f64 timestamp_s, uint8 is_keyframe,
//                           f64[4] cam_from_world rotation [x y z w], f64[3] translation,
//                           f64[3] ground normal_in_cam, f64 ground distance_m,
//                           uint8 ground valid }                                  (102 bytes)
//   landmarks num_landmarks × { f64[3] point_in_world, uint8 valid }              (25 bytes)
//   observations num_observations × { int32 frame_id, int32 landmark_id,
//                           f64[3] measurement (u_left, v, u_right), int32 octave,
//                           uint8 has_right }                                     (37 bytes)
//   trailer  char[8] "PVMSEND\0"
//
// f64 is an IEEE-754 double, all integers little-endian. Reading validates everything it can:
// magic, version, sizes (a truncated or over-long file is an error naming the byte offset and
// the record), observation ids in range, finite values, non-zero quaternions.

#include <string>

#include "ba/sparse_map.h"

namespace pavemap {

inline constexpr char kSparseMapFileName[] = "map.bin";

// Writes atomically (io's AtomicFile). Throws std::runtime_error naming the path on I/O
// failure, std::invalid_argument when an observation's ids are out of range.
void WriteSparseMap(const std::string& path, const SparseMap& map);

// Throws InputError naming the path, the byte offset and what was expected.
SparseMap ReadSparseMap(const std::string& path);

// The same, on bytes in memory; `path` only names the source in error messages.
std::string SerializeSparseMap(const SparseMap& map);
SparseMap DeserializeSparseMap(const std::string& bytes, const std::string& path);

}  // namespace pavemap
