#pragma once

// Damage candidates (potholes): connected regions of the map whose height above the road is
// below a threshold, over a minimum area, that lie inside the mapped road (enclosure) and are
// deep relative to the local height noise (significance); see docs/mapping.md. Cracks (a few
// mm wide, <= 1 cm deep) are below the map's resolution and are not candidates.
//
// The detector is a MapPointSink. It keeps the grid cells that hold depressed points (a small
// share of a road at 2.5-4 m, but 15-17 % at 5.5-7 m), one occupancy bit per cell of the map
// (for the enclosure test) and a 64-bin histogram of heights above the road per noise block:
// about 1.3 kB per m^2 plus ~70 B per depressed cell, and the depth sum and count of every cell
// for the noise maximum of the max depth (6 B per 2 cm cell: 15 kB per m^2), but only near the
// part of the map that is not finished yet: fed tile by tile, it decides each region as soon
// as every tile its tests read from is finished and then forgets that area (docs/mapping.md).

#include <Eigen/Core>
#include <array>
#include <bitset>
#include <cstdint>
#include <functional>
#include <limits>
#include <string>
#include <unordered_map>
#include <unordered_set>
#include <utility>
#include <vector>

#include "geo/enu.h"
#include "mapping/map_point.h"
#include "mapping/mapping_options.h"

namespace pavemap {

struct DamageCandidate {
  int id = 0;  // 1-based, in a deterministic order (by the region's lowest cell, y then x)
  Eigen::Vector3d centre_in_map = Eigen::Vector3d::Zero();
  double area_m2 = 0.0;  // the cells deeper than the threshold
  // Rim to rim: the region grown over the 8-connected cells whose disc-mean depth (all
  // points) is more than kRimSigmas disc-noise sigmas, i.e. to where the map returns to the
  // road's noise (results/mapping_area.md). NaN without a noise estimate around the region.
  double rim_area_m2 = std::numeric_limits<double>::quiet_NaN();
  double max_depth_m = 0.0;   // positive: below the road
  // What was taken off the deepest disc mean to give max_depth_m: the mean, over copies of
  // the candidate's floor placed on the intact road nearby, of the deepest disc mean there
  // (the noise's maximum; DamageOptions::subtract_noise_maximum). NaN: not estimated (the
  // option is off, or fewer than kMinNoiseCopies copies fit), max_depth_m is the raw maximum.
  double max_depth_noise_m = std::numeric_limits<double>::quiet_NaN();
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
  // Regions decided while the map was still being made (as their part of the map finished).
  int closed_early = 0;
  // Checks of the early decisions, 0 when they are exactly those of a detector that keeps the
  // whole map: points that fell more than DamageDetector::kTileOverhangM outside the tile
  // that emitted them, and regions whose noise estimate reaches blocks farther than the
  // dependency reach from all of their cells (possible only for regions several metres
  // across), so that the blocks may have been released already.
  long points_beyond_tile = 0;
  int far_noise_regions = 0;
  // The farthest a point lay outside the tile that emitted it (metres; <= 0: all inside).
  double max_tile_overhang_m = 0.0;
};

// What the detector holds (current and largest so far): depressed cells, occupancy chunks of
// 64 x 64 cells, noise blocks.
struct DamageMemory {
  size_t cells = 0, max_cells = 0;
  size_t chunks = 0, max_chunks = 0;
  size_t noise_blocks = 0, max_noise_blocks = 0;
};

class DamageDetector : public MapPointSink {
 public:
  // How far (metres) a tile's points may lie outside its square for the early decisions to
  // hold (DamageStats::points_beyond_tile counts the others). The height smoothing moves a
  // point by its height change (centimetres) times the horizontal part of the surface
  // normal (a few per cent): millimetres.
  static constexpr double kTileOverhangM = 0.25;
  // The noise maximum (CompareWithRoad): the floor is the region's cells whose disc depth lies
  // within kFloorSigmas disc-noise sigmas of the deepest. The deepest reads 1-2 sigma above
  // the true floor, so a floor cell stays in unless its own noise is 1-2 sigma below zero
  // (it stays with 84-98 % probability). It needs this many copies on the road.
  static constexpr double kFloorSigmas = 3.0;
  static constexpr int kMinNoiseCopies = 4;
  // DamageCandidate::rim_area_m2 grows the region while the disc-mean depth exceeds this many
  // disc-noise sigmas (the usual level for "different from the noise").
  static constexpr double kRimSigmas = 3.0;

  // ground_from_map: rows x, y, up of the ground-aligned frame (DepthFusion::ground_from_map).
  DamageDetector(const DamageOptions& options, const Eigen::Matrix3d& ground_from_map);

  // Points of unknown origin: kept until Candidates, and from then on nothing is decided
  // early (a later point could fall anywhere).
  void Consume(const std::vector<MapPoint>& points) override;
  // The points of one finished tile (DepthFusion). Regions whose whole neighbourhood (the
  // cells, occupancy and noise blocks their tests read) lies in finished tiles are decided
  // now, and the state no undecided or future region can read is released, so the memory
  // follows the unfinished part of the map, not the flight (docs/mapping.md).
  void ConsumeTile(const MapTile& tile, const std::vector<MapPoint>& points) override;
  // The candidates among the regions found so far (decided early or not), numbered as if
  // the whole map had been examined at once; `stats` (optional) says what was dropped.
  std::vector<DamageCandidate> Candidates(DamageStats* stats = nullptr) const;
  // Depressed cells in memory.
  size_t num_cells() const { return memory_.cells; }
  const DamageMemory& memory() const { return memory_; }
  // Local height noise at a ground-frame position (x, y): 1.4826 x the median of the heights
  // above the road in the 3 x 3 noise blocks around it; NaN with fewer than 30 such heights.
  double NoiseSigma(const Eigen::Vector2d& ground_xy) const;

 private:
  struct Cell {
    int num_points = 0;
    bool decided = false;  // its region has been decided (it stays as context)
    double sum_depth = 0.0;
    Eigen::Vector3d sum_position = Eigen::Vector3d::Zero();
  };
  static constexpr int kChunkShift = 6;  // occupancy and cells in chunks of 64 x 64 cells
  static constexpr int kChunkCellCount = 1 << (2 * kChunkShift);
  static constexpr int kNoiseBins = 64;
  using Bits = std::bitset<(1 << kChunkShift) * (1 << kChunkShift)>;
  using Histogram = std::array<std::uint32_t, kNoiseBins>;
  struct Chunk {
    Bits occupied;
    // Every counted point's depth (-height) summed per cell, and the count (saturating): the
    // intact road's disc means for the noise maximum. Sized on the chunk's first point.
    std::vector<float> depth_sum;
    std::vector<std::uint16_t> depth_count;
    std::unordered_map<int, Cell> cells;  // key: (iy & 63) << 6 | (ix & 63)
    int open_cells = 0;                   // cells whose region is not decided
  };
  using CellIndex = std::pair<int, int>;  // (iy, ix): the order regions are numbered in
  // A decided candidate, numbered when the candidates are listed.
  struct Decided {
    CellIndex seed;
    DamageCandidate candidate;
  };
  static long long Key(int ix, int iy) {
    return (static_cast<long long>(iy) << 32) ^ static_cast<unsigned int>(ix);
  }
  void AddPoints(const std::vector<MapPoint>& points, const MapTile* tile);
  const Cell* FindCell(int ix, int iy) const;
  bool Occupied(int ix, int iy) const;
  // The map continues between border_margin_m and border_margin_m + enclosure_reach_m in
  // all 8 directions.
  bool Interior(int ix, int iy) const;
  // The cells 8-connected to `seed` among the undecided ones, in breadth-first order from it
  // (the order the sums are taken in).
  std::vector<CellIndex> Region(const CellIndex& seed) const;
  // The tests of one region (cells in Region order from its lowest cell); counts into
  // `counts`, true with the candidate (id unset) when it is one.
  bool Evaluate(const std::vector<CellIndex>& region, DamageStats* counts,
                DamageCandidate* candidate) const;
  // What the region is compared with on the intact road around it (CompareWithRoad).
  struct RoadComparison {
    // The expected deepest disc mean of noise over the region's floor (the cells whose disc
    // depth is within kFloorSigmas of the deepest), measured on copies of the floor on the
    // road nearby; NaN with fewer than kMinNoiseCopies copies.
    double noise_maximum_m = std::numeric_limits<double>::quiet_NaN();
    // DamageCandidate::rim_area_m2; NaN (as the above) without a disc-noise estimate.
    double rim_area_m2 = std::numeric_limits<double>::quiet_NaN();
  };
  // `disc_depth`: the region cells' disc depths in region order; `raw_max_depth` their largest.
  RoadComparison CompareWithRoad(const std::vector<CellIndex>& region,
                                 const std::vector<double>& disc_depth,
                                 double raw_max_depth) const;
  // True when every tile that could still put a point within `reach_m` of the ground-frame
  // box [x0, x1] x [y0, y1] has been emitted.
  bool Final(double x0, double y0, double x1, double y1, double reach_m) const;
  // Decides the undecided regions near `tile` that have become final, then releases the
  // chunks and noise blocks that nothing undecided lies near.
  void CloseAndRelease(const MapTile& tile);
  void UpdateMemory();

  DamageOptions options_;
  Eigen::Matrix3d ground_from_map_;
  // How far from a region's cells (its box, for the noise) its tests read, metres.
  double reach_m_ = 0.0;
  std::unordered_map<long long, Chunk> chunks_;
  std::unordered_map<long long, Histogram> noise_;
  // Early decisions: on while every point came with its tile, in one tile grid.
  bool early_ = true;
  double tile_size_m_ = 0.0;
  std::unordered_set<long long> emitted_;  // tiles (Key(x, y)) already consumed
  bool released_any_ = false;
  long points_beyond_tile_ = 0;
  double max_tile_overhang_m_ = -std::numeric_limits<double>::infinity();
  std::vector<Decided> decided_;
  DamageStats decided_stats_;
  DamageMemory memory_;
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
