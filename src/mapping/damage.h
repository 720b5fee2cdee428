#pragma once

// Damage candidates: connected regions of the map whose height above the road is below a
// threshold, over a minimum area. The detector is a MapPointSink: it keeps only the grid
// cells that hold such points (damage is a small share of a road), so its memory does not
// grow with the length of the flight.

#include <Eigen/Core>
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
  // Convex hull of the region's cells, counter-clockwise seen from above, in the map frame.
  std::vector<Eigen::Vector3d> polygon_in_map;
};

class DamageDetector : public MapPointSink {
 public:
  // ground_from_map: rows x, y, up of the ground-aligned frame (DepthFusion::ground_from_map).
  DamageDetector(const DamageOptions& options, const Eigen::Matrix3d& ground_from_map);

  void Consume(const std::vector<MapPoint>& points) override;
  // The regions found so far.
  std::vector<DamageCandidate> Candidates() const;
  size_t num_cells() const { return cells_.size(); }

 private:
  struct Cell {
    int num_points = 0;
    double sum_depth = 0.0;
    Eigen::Vector3d sum_position = Eigen::Vector3d::Zero();
  };
  static long long Key(int ix, int iy) {
    return (static_cast<long long>(iy) << 32) ^ static_cast<unsigned int>(ix);
  }

  DamageOptions options_;
  Eigen::Matrix3d ground_from_map_;
  std::unordered_map<long long, Cell> cells_;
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
