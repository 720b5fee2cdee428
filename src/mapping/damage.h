#pragma once

// Damage candidates (potholes): connected regions of the map whose height above the road is
// below a threshold, over a minimum area, that lie inside the mapped road (enclosure) and are
// deep relative to the local height noise (significance); see docs/mapping.md. Cracks (a few
// mm wide, <= 1 cm deep) are below the map's resolution and are not candidates.
//
// The detector is a MapPointSink. It keeps the grid cells that hold depressed points (a small
// share of a road at 2.5-4 m, but 15-17 % at 5.5-7 m), one occupancy bit per cell of the map
// (for the enclosure test) and a 64-bin histogram of heights above the road per noise block:
// about 1.3 kB per m^2 of map plus ~70 B per depressed cell (docs/mapping.md).

#include <Eigen/Core>
#include <array>
#include <bitset>
#include <cstdint>
#include <functional>
#include <string>
#include <unordered_map>
#include <vector>

#include "geo/enu.h"
#include "mapping/map_point.h"
#include "mapping/mapping_options.h"

namespace pavemap {

struct DamageCandidate {
  int id = 0;  // 1-based, in a deterministic order (by the region's lowest cell, y then x)
  Eigen::Vector3d centre_in_map = Eigen::Vector3d::Zero();
  double area_m2 = 0.0;
  double max_depth_m = 0.0;   // positive: below the road
  double mean_depth_m = 0.0;  // positive
  int num_points = 0;
  // Local height noise (metres, see DamageOptions::noise_block_m) and mean depth / noise.
  double noise_sigma_m = 0.0;
  double significance = 0.0;
  // Convex hull of the region's cells, counter-clockwise seen from above, in the map frame.
  std::vector<Eigen::Vector3d> polygon_in_map;
};

// Why the depressed regions that are not candidates were dropped.
struct DamageStats {
  int regions = 0;           // connected regions of depressed cells
  int rejected_small = 0;    // area < min_area_m2
  int rejected_border = 0;   // less than min_area_m2 of it inside the map (enclosure)
  int rejected_noise = 0;    // not deep enough relative to the local noise (or no noise estimate)
  int candidates = 0;
};

class DamageDetector : public MapPointSink {
 public:
  // ground_from_map: rows x, y, up of the ground-aligned frame (DepthFusion::ground_from_map).
  DamageDetector(const DamageOptions& options, const Eigen::Matrix3d& ground_from_map);

  void Consume(const std::vector<MapPoint>& points) override;
  // The candidates among the regions found so far; `stats` (optional) says what was dropped.
  std::vector<DamageCandidate> Candidates(DamageStats* stats = nullptr) const;
  size_t num_cells() const { return cells_.size(); }
  // Local height noise at a ground-frame position (x, y): 1.4826 x the median of the heights
  // above the road in the 3 x 3 noise blocks around it; NaN with fewer than 30 such heights.
  double NoiseSigma(const Eigen::Vector2d& ground_xy) const;

 private:
  struct Cell {
    int num_points = 0;
    double sum_depth = 0.0;
    Eigen::Vector3d sum_position = Eigen::Vector3d::Zero();
  };
  static constexpr int kChunkShift = 6;  // occupancy chunks of 64 x 64 cells
  static constexpr int kNoiseBins = 64;
  using Chunk = std::bitset<(1 << kChunkShift) * (1 << kChunkShift)>;
  using Histogram = std::array<std::uint32_t, kNoiseBins>;
  static long long Key(int ix, int iy) {
    return (static_cast<long long>(iy) << 32) ^ static_cast<unsigned int>(ix);
  }
  bool Occupied(int ix, int iy) const;
  // The map continues between border_margin_m and border_margin_m + enclosure_reach_m in
  // all 8 directions.
  bool Interior(int ix, int iy) const;

  DamageOptions options_;
  Eigen::Matrix3d ground_from_map_;
  std::unordered_map<long long, Cell> cells_;
  std::unordered_map<long long, Chunk> occupied_;
  std::unordered_map<long long, Histogram> noise_;
};

// Map frame -> WGS84; empty when the map is not georeferenced.
using MapToGeodetic = std::function<GeodeticPoint(const Eigen::Vector3d& point_in_map)>;

// damage.csv: id, centre lat/lon (empty without georeference), centre x/y/z in the map frame,
// area_m2, max_depth_m, mean_depth_m, num_points, polygon as WKT (lon lat when georeferenced,
// else map x y). Atomic.
void WriteDamageCsv(const std::string& path, const std::vector<DamageCandidate>& candidates,
                    const MapToGeodetic& to_geodetic);
// damage.geojson: a FeatureCollection of Polygons (RFC 7946, lon/lat WGS84) with the same
// properties. Needs the georeference (throws std::invalid_argument without it). Atomic.
void WriteDamageGeoJson(const std::string& path, const std::vector<DamageCandidate>& candidates,
                        const MapToGeodetic& to_geodetic);

}  // namespace pavemap
