#pragma once

// map.ply: binary little-endian PLY as DESIGN.md specifies, written tile by tile (the points
// go to a staging file next to the destination; Commit writes the header with the final
// count and the points atomically), and read back for tests and evaluation.
//
//   element vertex N
//   property double x / y / z            map frame, metres (local ENU when georeferenced)
//   property uchar red / green / blue
//   property float nx / ny / nz          unit normal, pointing up
//   property float scalar_height         metres above the local road surface (potholes < 0)
//   property float scalar_confidence     [0, 1]
//   property float scalar_observations   keyframes that saw the point (an integer)

#include <fstream>
#include <string>
#include <vector>

#include "geo/enu.h"
#include "mapping/map_point.h"

namespace pavemap {

// What the map frame is, for the header comments.
struct MapGeoreference {
  // True: the map frame is local ENU about `origin`. False: the odometry world frame (the
  // first left-camera frame).
  bool georeferenced = false;
  GeodeticPoint origin;
};

class PlyMapWriter : public MapPointSink {
 public:
  PlyMapWriter(std::string path, MapGeoreference georeference);
  ~PlyMapWriter() override;
  PlyMapWriter(const PlyMapWriter&) = delete;
  PlyMapWriter& operator=(const PlyMapWriter&) = delete;

  void Consume(const std::vector<MapPoint>& points) override;
  // Writes path atomically (header + every point consumed) and removes the staging file.
  // Throws std::runtime_error naming the path when writing fails.
  void Commit();
  long num_points() const { return num_points_; }

 private:
  std::string path_;
  std::string staging_path_;
  MapGeoreference georeference_;
  std::ofstream staging_;
  long num_points_ = 0;
  bool committed_ = false;
};

// Writes points in one go (single pairs, tests).
void WritePlyMap(const std::string& path, const std::vector<MapPoint>& points,
                 const MapGeoreference& georeference);

// Reads a map.ply written by PlyMapWriter (exactly its property layout). InputError naming
// the file and what was expected otherwise. `comments` (optional) receives the header
// comments without the "comment " prefix.
std::vector<MapPoint> ReadPlyMap(const std::string& path, std::vector<std::string>* comments);

}  // namespace pavemap
