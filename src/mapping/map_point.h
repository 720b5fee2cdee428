#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <vector>

namespace pavemap {

// One point of the dense pavement map, in the map frame (local ENU when the flight is
// georeferenced, else the odometry world frame).
struct MapPoint {
  Eigen::Vector3d position_in_map = Eigen::Vector3d::Zero();
  Eigen::Vector3f normal_in_map = Eigen::Vector3f(0.f, 0.f, 1.f);  // unit, pointing up
  std::uint8_t red = 0, green = 0, blue = 0;
  // Signed distance to the locally fitted road surface, metres (potholes negative).
  float height_m = 0.f;
  // In [0, 1]: how well supported and how precise the fused point is.
  float confidence = 0.f;
  // Number of keyframes that observed the point.
  int observations = 0;
};

// One finished tile of DepthFusion: the square [x, x + 1) size_m by [y, y + 1) size_m of the
// ground-aligned frame ground_from_map (rows: x, y horizontal, up). Its points lie in the
// square, up to the height smoothing's small move along the surface normal (millimetres), and
// each tile is emitted once: no later point comes from it.
struct MapTile {
  int x = 0;
  int y = 0;
  double size_m = 0.0;
  Eigen::Matrix3d ground_from_map = Eigen::Matrix3d::Identity();
};

// Receives the finished map tile by tile (points of one tile at a time, in a deterministic
// order), so that writers and detectors never need the whole map in memory.
class MapPointSink {
 public:
  virtual ~MapPointSink() = default;
  virtual void Consume(const std::vector<MapPoint>& points) = 0;
  // The points of one finished tile (DepthFusion calls this once per tile). By default they
  // go to Consume; a sink that keeps state per area (DamageDetector) also learns which part
  // of the map can no longer change and releases what no later point can affect.
  virtual void ConsumeTile(const MapTile& tile, const std::vector<MapPoint>& points) {
    (void)tile;
    Consume(points);
  }
};

// Keeps every point (tests, single stereo pairs): not for long flights.
class CollectingSink : public MapPointSink {
 public:
  void Consume(const std::vector<MapPoint>& points) override {
    points_.insert(points_.end(), points.begin(), points.end());
  }
  const std::vector<MapPoint>& points() const { return points_; }

 private:
  std::vector<MapPoint> points_;
};

}  // namespace pavemap
