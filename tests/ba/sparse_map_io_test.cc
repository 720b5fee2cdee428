#include "ba/sparse_map_io.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <random>
#include <stdexcept>

#include "core/error.h"
#include "io/atomic_write.h"
#include "support/test_support.h"

namespace pavemap {
namespace {

using ::testing::HasSubstr;

SparseMap RandomMap(int num_frames, int num_landmarks, int num_observations, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> uniform(-1.0, 1.0);
  SparseMap map;
  map.rig.fx = 431.25;
  map.rig.baseline_m = 0.075;
  map.rig.gps_lever_arm_m = Eigen::Vector3d(0.01, -0.02, 0.3);
  map.normal_in_world = Eigen::Vector3d(0.01, 0.02, -1.0).normalized();
  for (int i = 0; i < num_frames; ++i) {
    MapFrame frame;
    frame.frame_index = 3 * i;
    frame.timestamp_s = 0.1 * i + 1e-7;
    frame.is_keyframe = i % 3 == 0;
    frame.cam_from_world =
        Rigid3d(Eigen::Quaterniond(uniform(rng), uniform(rng), uniform(rng), uniform(rng) + 2.0),
                Eigen::Vector3d(uniform(rng), uniform(rng), uniform(rng)));
    frame.ground.normal_in_cam = Eigen::Vector3d(uniform(rng), uniform(rng), -3).normalized();
    frame.ground.distance_m = 2.0 + uniform(rng);
    frame.ground.valid = i % 4 != 1 && i % 4 != 2;
    frame.ground.measured = i % 4 != 2;  // as the VO without the factor leaves non-keyframes
    map.frames.push_back(frame);
  }
  for (int i = 0; i < num_landmarks; ++i) {
    map.landmarks.push_back({Eigen::Vector3d(uniform(rng), uniform(rng), 5 + uniform(rng)),
                             i % 5 != 2});
  }
  std::uniform_int_distribution<int> frame_id(0, num_frames - 1);
  std::uniform_int_distribution<int> landmark_id(0, num_landmarks - 1);
  for (int i = 0; i < num_observations; ++i) {
    StereoObservation observation;
    observation.frame_id = frame_id(rng);
    observation.landmark_id = landmark_id(rng);
    observation.measurement = Eigen::Vector3d(400 * uniform(rng), 200 * uniform(rng), 1.0 / 3.0);
    observation.octave = i % 4;
    observation.has_right = i % 7 != 0;
    map.observations.push_back(observation);
  }
  return map;
}

void ExpectMapsEqual(const SparseMap& a, const SparseMap& b) {
  EXPECT_EQ(a.rig.width, b.rig.width);
  EXPECT_EQ(a.rig.height, b.rig.height);
  EXPECT_EQ(a.rig.fx, b.rig.fx);
  EXPECT_EQ(a.rig.fy, b.rig.fy);
  EXPECT_EQ(a.rig.cx, b.rig.cx);
  EXPECT_EQ(a.rig.cy, b.rig.cy);
  EXPECT_EQ(a.rig.baseline_m, b.rig.baseline_m);
  EXPECT_EQ(a.rig.gps_lever_arm_m, b.rig.gps_lever_arm_m);
  EXPECT_EQ(a.normal_in_world, b.normal_in_world);
  ASSERT_EQ(a.frames.size(), b.frames.size());
  for (size_t i = 0; i < a.frames.size(); ++i) {
    EXPECT_EQ(a.frames[i].frame_index, b.frames[i].frame_index);
    EXPECT_EQ(a.frames[i].timestamp_s, b.frames[i].timestamp_s);
    EXPECT_EQ(a.frames[i].is_keyframe, b.frames[i].is_keyframe);
    // Bit-exact: the writer stores the doubles, the reader does not renormalise by more than
    // rounding (Rigid3d normalises an already unit quaternion).
    EXPECT_TRUE(a.frames[i].cam_from_world.rotation.coeffs().isApprox(
        b.frames[i].cam_from_world.rotation.coeffs(), 1e-15));
    EXPECT_EQ(a.frames[i].cam_from_world.translation, b.frames[i].cam_from_world.translation);
    EXPECT_EQ(a.frames[i].ground.normal_in_cam, b.frames[i].ground.normal_in_cam);
    EXPECT_EQ(a.frames[i].ground.distance_m, b.frames[i].ground.distance_m);
    EXPECT_EQ(a.frames[i].ground.valid, b.frames[i].ground.valid);
    EXPECT_EQ(a.frames[i].ground.measured, b.frames[i].ground.measured);
  }
  ASSERT_EQ(a.landmarks.size(), b.landmarks.size());
  for (size_t i = 0; i < a.landmarks.size(); ++i) {
    EXPECT_EQ(a.landmarks[i].point_in_world, b.landmarks[i].point_in_world);
    EXPECT_EQ(a.landmarks[i].valid, b.landmarks[i].valid);
  }
  ASSERT_EQ(a.observations.size(), b.observations.size());
  for (size_t i = 0; i < a.observations.size(); ++i) {
    EXPECT_EQ(a.observations[i].frame_id, b.observations[i].frame_id);
    EXPECT_EQ(a.observations[i].landmark_id, b.observations[i].landmark_id);
    EXPECT_EQ(a.observations[i].measurement, b.observations[i].measurement);
    EXPECT_EQ(a.observations[i].octave, b.observations[i].octave);
    EXPECT_EQ(a.observations[i].has_right, b.observations[i].has_right);
  }
}

TEST(SparseMapIo, RoundTripsThroughFile) {
  testing::TempDir dir;
  const SparseMap map = RandomMap(20, 50, 300, 1);
  const std::string path = dir.File(kSparseMapFileName);
  WriteSparseMap(path, map);
  ExpectMapsEqual(map, ReadSparseMap(path));
  // Only the final file remains (the atomic writer's temporary is renamed).
  int files = 0;
  for (const auto& entry : std::filesystem::directory_iterator(dir.path())) {
    (void)entry;
    ++files;
  }
  EXPECT_EQ(files, 1);
}

TEST(SparseMapIo, LayoutSizeAndLittleEndianHeader) {
  const SparseMap map = RandomMap(4, 6, 9, 2);
  const std::string bytes = SerializeSparseMap(map);
  // The documented record sizes: header 36, rig 72, normal 24, frames 102, landmarks 25,
  // observations 37, trailer 8.
  EXPECT_EQ(bytes.size(), 36u + 72 + 24 + 4 * 102 + 6 * 25 + 9 * 37 + 8);
  EXPECT_EQ(bytes.substr(0, 8), "PVMSPARS");
  EXPECT_EQ(bytes[8], 2);  // version 2, least significant byte first
  EXPECT_EQ(bytes[9], 0);
  EXPECT_EQ(bytes[12], 4);  // num_frames
  EXPECT_EQ(bytes[20], 6);  // num_landmarks
  EXPECT_EQ(bytes[28], 9);  // num_observations
}

// The frame record's last byte: 0 invalid, 1 valid, 2 not measured (version 2 only).
TEST(SparseMapIo, GroundStatesAndVersionOneFiles) {
  const SparseMap map = RandomMap(4, 6, 9, 2);  // frames 0..3: valid, invalid, unmeasured, valid
  std::string bytes = SerializeSparseMap(map);
  const size_t first_frame = 36 + 72 + 24;
  const auto ground_byte = [&](int frame) { return first_frame + frame * 102 + 101; };
  EXPECT_EQ(bytes[ground_byte(0)], 1);
  EXPECT_EQ(bytes[ground_byte(1)], 0);
  EXPECT_EQ(bytes[ground_byte(2)], 2);
  const SparseMap read = DeserializeSparseMap(bytes, "m.bin");
  EXPECT_FALSE(read.frames[2].ground.measured);
  EXPECT_FALSE(read.frames[2].ground.valid);
  EXPECT_TRUE(read.frames[1].ground.measured);

  // Version 1 (before "not measured" existed) is read, its grounds all measured...
  std::string version_1 = bytes;
  version_1[8] = 1;
  version_1[ground_byte(2)] = 0;
  const SparseMap old = DeserializeSparseMap(version_1, "old.bin");
  for (const MapFrame& frame : old.frames) EXPECT_TRUE(frame.ground.measured);
  EXPECT_TRUE(old.frames[0].ground.valid);
  EXPECT_FALSE(old.frames[2].ground.valid);
  // ... and a 2 there is corrupt, as is a 3 in version 2.
  version_1[ground_byte(2)] = 2;
  bytes[ground_byte(2)] = 3;
  for (const std::string& bad : {version_1, bytes}) {
    EXPECT_THROW(
        {
          try {
            DeserializeSparseMap(bad, "m.bin");
          } catch (const InputError& error) {
            EXPECT_THAT(error.what(), HasSubstr("frame 2 ground must be 0 to"));
            throw;
          }
        },
        InputError);
  }
}

TEST(SparseMapIo, EmptyMapRoundTrips) {
  SparseMap map;
  ExpectMapsEqual(map, DeserializeSparseMap(SerializeSparseMap(map), "empty"));
}

TEST(SparseMapIo, TruncationIsAnInputErrorNamingTheFile) {
  const std::string bytes = SerializeSparseMap(RandomMap(5, 10, 20, 3));
  for (size_t size : {size_t{0}, size_t{7}, size_t{30}, size_t{100}, bytes.size() - 1}) {
    try {
      DeserializeSparseMap(bytes.substr(0, size), "out/map.bin");
      ADD_FAILURE() << "accepted a file truncated to " << size << " bytes";
    } catch (const InputError& error) {
      EXPECT_THAT(error.what(), HasSubstr("out/map.bin"));
      EXPECT_THAT(error.what(), HasSubstr("truncated"));
    }
  }
}

TEST(SparseMapIo, RejectsBadMagicVersionTrailingDataAndBadIds) {
  const std::string good = SerializeSparseMap(RandomMap(5, 10, 20, 4));
  std::string bad_magic = good;
  bad_magic[0] = 'X';
  EXPECT_THROW(
      {
        try {
          DeserializeSparseMap(bad_magic, "m.bin");
        } catch (const InputError& error) {
          EXPECT_THAT(error.what(), HasSubstr("not a pavemap sparse map"));
          throw;
        }
      },
      InputError);

  std::string bad_version = good;
  bad_version[8] = 9;
  EXPECT_THROW(
      {
        try {
          DeserializeSparseMap(bad_version, "m.bin");
        } catch (const InputError& error) {
          EXPECT_THAT(error.what(), HasSubstr("unsupported sparse-map version 9"));
          throw;
        }
      },
      InputError);

  EXPECT_THROW(DeserializeSparseMap(good + "x", "m.bin"), InputError);

  // The first observation's landmark id (bytes 4..7 of its record) set out of range.
  std::string bad_id = good;
  const size_t first_observation = 36 + 72 + 24 + 5 * 102 + 10 * 25;
  bad_id[first_observation + 4] = 100;
  bad_id[first_observation + 5] = 0;
  bad_id[first_observation + 6] = 0;
  bad_id[first_observation + 7] = 0;
  EXPECT_THROW(
      {
        try {
          DeserializeSparseMap(bad_id, "m.bin");
        } catch (const InputError& error) {
          EXPECT_THAT(error.what(), HasSubstr("observation 0 refers to landmark 100"));
          throw;
        }
      },
      InputError);

  // A corrupt end marker.
  std::string bad_trailer = good;
  bad_trailer[bad_trailer.size() - 2] = 'Z';
  EXPECT_THROW(DeserializeSparseMap(bad_trailer, "m.bin"), InputError);
}

TEST(SparseMapIo, MissingFileIsAnInputError) {
  EXPECT_THROW(ReadSparseMap("/nonexistent/dir/map.bin"), InputError);
}

TEST(SparseMapIo, WriterRejectsDanglingObservation) {
  SparseMap map = RandomMap(2, 2, 1, 5);
  map.observations[0].landmark_id = 7;
  EXPECT_THROW(SerializeSparseMap(map), std::invalid_argument);
}


// A map whose observations are in frame order, as the VO writes them.
SparseMap SortedRandomMap(int num_frames, int num_landmarks, int num_observations, unsigned seed) {
  SparseMap map = RandomMap(num_frames, num_landmarks, num_observations, seed);
  std::stable_sort(map.observations.begin(), map.observations.end(),
                   [](const StereoObservation& a, const StereoObservation& b) {
                     return a.frame_id < b.frame_id;
                   });
  return map;
}

TEST(SparseMapIo, StreamedWriterWritesTheSameBytes) {
  testing::TempDir dir;
  // 60000 observations are 2.2 MB: the 1 MiB buffers fill and refill several times.
  const SparseMap map = SortedRandomMap(300, 2000, 60000, 6);
  const std::string path = dir.File("streamed.bin");
  SparseMapWriter writer(path, map, map.observations.size());
  for (const StereoObservation& observation : map.observations) writer.Add(observation);
  writer.Commit();
  EXPECT_TRUE(testing::ReadTextFile(path) == SerializeSparseMap(map));
  WriteSparseMap(dir.File("whole.bin"), map);
  EXPECT_TRUE(testing::ReadTextFile(dir.File("whole.bin")) == SerializeSparseMap(map));
  ExpectMapsEqual(map, ReadSparseMap(path));
}

TEST(SparseMapIo, StreamedWriterChecksTheAnnouncedCount) {
  testing::TempDir dir;
  const SparseMap map = RandomMap(3, 4, 5, 7);
  {
    SparseMapWriter writer(dir.File("short.bin"), map, 5);
    for (int i = 0; i < 4; ++i) writer.Add(map.observations[i]);
    EXPECT_THROW(writer.Commit(), std::invalid_argument);
  }
  {
    SparseMapWriter writer(dir.File("long.bin"), map, 1);
    writer.Add(map.observations[0]);
    EXPECT_THROW(writer.Add(map.observations[1]), std::invalid_argument);
  }
  // Nothing half-written is left under the final names.
  EXPECT_FALSE(std::filesystem::exists(dir.File("short.bin")));
  EXPECT_FALSE(std::filesystem::exists(dir.File("long.bin")));
}

TEST(SparseMapIo, PartialReadsLoadOnlyWhatTheyName) {
  testing::TempDir dir;
  const SparseMap map = SortedRandomMap(40, 100, 3000, 8);
  const std::string path = dir.File(kSparseMapFileName);
  WriteSparseMap(path, map);

  SparseMapFileInfo info;
  SparseMap frames_only = ReadSparseMap(path, SparseMapParts::kFramesOnly, &info);
  EXPECT_EQ(info.num_observations, 3000u);
  EXPECT_TRUE(frames_only.landmarks.empty());
  EXPECT_TRUE(frames_only.observations.empty());
  SparseMap expected = map;
  expected.landmarks.clear();
  expected.observations.clear();
  ExpectMapsEqual(expected, frames_only);

  const SparseMap keyframes = ReadSparseMap(path, SparseMapParts::kKeyframeObservations, &info);
  EXPECT_TRUE(info.observations_in_frame_order);
  expected = map;
  expected.observations.clear();
  for (const StereoObservation& observation : map.observations) {
    if (map.frames[observation.frame_id].is_keyframe) expected.observations.push_back(observation);
  }
  ASSERT_GT(expected.observations.size(), 500u);
  ASSERT_LT(expected.observations.size(), map.observations.size());
  ExpectMapsEqual(expected, keyframes);

  // The order flag: a map whose observations go back in frame id.
  WriteSparseMap(path, RandomMap(40, 100, 3000, 8));
  ReadSparseMap(path, SparseMapParts::kAll, &info);
  EXPECT_FALSE(info.observations_in_frame_order);
}

TEST(SparseMapIo, FramesOnlyReadStillChecksTheFileSizeAndTrailer) {
  testing::TempDir dir;
  const std::string bytes = SerializeSparseMap(RandomMap(5, 10, 20, 9));
  const std::string path = dir.File("m.bin");
  WriteFileAtomically(path, bytes.substr(0, bytes.size() - 1));
  EXPECT_THROW(ReadSparseMap(path, SparseMapParts::kFramesOnly), InputError);
  std::string bad_trailer = bytes;
  bad_trailer[bad_trailer.size() - 2] = 'Z';
  WriteFileAtomically(path, bad_trailer);
  EXPECT_THROW(ReadSparseMap(path, SparseMapParts::kFramesOnly), InputError);
}

TEST(SparseMapIo, ObservationReaderStreamsEveryObservationInChunks) {
  testing::TempDir dir;
  const SparseMap map = RandomMap(30, 80, 70000, 10);
  const std::string path = dir.File(kSparseMapFileName);
  WriteSparseMap(path, map);
  SparseMapObservationReader reader(path);
  EXPECT_EQ(reader.num_observations(), 70000u);
  SparseMap streamed = map;
  streamed.observations.clear();
  std::vector<StereoObservation> chunk;
  while (reader.Read(997, &chunk)) {
    EXPECT_LE(chunk.size(), 997u);
    streamed.observations.insert(streamed.observations.end(), chunk.begin(), chunk.end());
  }
  EXPECT_TRUE(chunk.empty());
  ExpectMapsEqual(map, streamed);
  EXPECT_FALSE(reader.Read(10, &chunk));
}

TEST(SparseMapIo, ObservationReaderValidatesEachRecord) {
  testing::TempDir dir;
  std::string bytes = SerializeSparseMap(RandomMap(5, 10, 20, 4));
  const size_t third_observation = 36 + 72 + 24 + 5 * 102 + 10 * 25 + 2 * 37;
  bytes[third_observation] = 9;  // frame id 9 of 5 frames
  const std::string path = dir.File("m.bin");
  WriteFileAtomically(path, bytes);
  SparseMapObservationReader reader(path);
  std::vector<StereoObservation> chunk;
  EXPECT_TRUE(reader.Read(2, &chunk));
  try {
    reader.Read(2, &chunk);
    ADD_FAILURE() << "accepted an observation of frame 9";
  } catch (const InputError& error) {
    EXPECT_THAT(error.what(), HasSubstr("m.bin"));
    EXPECT_THAT(error.what(), HasSubstr("observation 2 refers to frame 9"));
  }
}
}  // namespace
}  // namespace pavemap
