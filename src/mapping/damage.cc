#include "mapping/damage.h"

#include <algorithm>
#include <cmath>
#include <iomanip>
#include <limits>
#include <map>
#include <unordered_set>
#include <nlohmann/json.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>
#include <stdexcept>

#include "io/atomic_write.h"
#include "io/json_file.h"

namespace pavemap {

namespace {

// Noise histogram bins: bin 0 holds [0, kBinBase), bin k >= 1 [kBinBase r^(k-1), kBinBase r^k)
// with r = BinRatio(bins) (bins 1 .. bins - 2 span 0.1 mm .. 10 cm, ~12 % wide each), the last
// bin everything above.
constexpr double kBinBase = 1e-4;
constexpr int kMinNoiseSamples = 30;

double BinRatio(int bins) { return std::pow(1000.0, 1.0 / (bins - 2)); }

int NoiseBin(double height, int bins) {
  if (height < kBinBase) return 0;
  const int k = 1 + static_cast<int>(std::floor(std::log(height / kBinBase) / std::log(BinRatio(bins))));
  return std::min(k, bins - 1);
}

// Edges of bin k (the median is interpolated geometrically inside its bin, linearly in bin 0).
double BinLower(int k, int bins) { return k == 0 ? 0.0 : kBinBase * std::pow(BinRatio(bins), k - 1); }
double BinUpper(int k, int bins) { return kBinBase * std::pow(BinRatio(bins), k); }

// floor(a / 2^shift), also for negative a.
int FloorDiv(int a, int shift) { return a >= 0 ? a >> shift : -((-(a + 1)) >> shift) - 1; }

// The cells of the max-depth disc: offsets within `radius` cells.
std::vector<std::pair<int, int>> DiscOffsets(int radius) {
  std::vector<std::pair<int, int>> offsets;
  for (int dy = -radius; dy <= radius; ++dy) {
    for (int dx = -radius; dx <= radius; ++dx) {
      if (dx * dx + dy * dy <= radius * radius) offsets.emplace_back(dx, dy);
    }
  }
  return offsets;
}

// Robust standard deviation: 1.4826 x the median absolute deviation from the median.
double RobustSigma(std::vector<double> values) {
  const auto median_of = [](std::vector<double>* v) {
    const auto mid = v->begin() + v->size() / 2;
    std::nth_element(v->begin(), mid, v->end());
    return *mid;
  };
  const double median = median_of(&values);
  for (double& v : values) v = std::abs(v - median);
  return 1.4826 * median_of(&values);
}

}  // namespace

DamageDetector::DamageDetector(const DamageOptions& options, const Eigen::Matrix3d& ground_from_map)
    : options_(options), ground_from_map_(ground_from_map) {
  options_.Check();
  // What a region's tests read, measured from its cells (from its box for the noise, whose
  // blocks are taken about the region's centre): the 8-neighbours (connectivity), the
  // enclosure rays (up to border_margin_m + enclosure_reach_m from a cell's centre, rounded
  // to cells), the max-depth disc, and the 3 x 3 noise blocks about the centre (within two
  // blocks of it). One cell more for rounding.
  const double cell = options_.cell_size_m;
  const double enclosure =
      options_.border_margin_m > 0.0 ? options_.border_margin_m + options_.enclosure_reach_m : 0.0;
  reach_m_ = std::max({enclosure + 2.0 * cell, 2.0 * options_.noise_block_m + cell,
                       options_.max_depth_radius_m + cell, cell});
}

void DamageDetector::AddPoints(const std::vector<MapPoint>& points, const MapTile* tile) {
  const double inv_cell = 1.0 / options_.cell_size_m;
  const double inv_block = 1.0 / options_.noise_block_m;
  constexpr int kMask = (1 << kChunkShift) - 1;
  long long chunk_key = 0;
  Chunk* chunk = nullptr;
  for (const MapPoint& point : points) {
    const Eigen::Vector3d xyh = ground_from_map_ * point.position_in_map;
    if (tile != nullptr) {
      const double size = tile->size_m;
      const double overhang = std::max({tile->x * size - xyh.x(), xyh.x() - (tile->x + 1) * size,
                                        tile->y * size - xyh.y(), xyh.y() - (tile->y + 1) * size});
      max_tile_overhang_m_ = std::max(max_tile_overhang_m_, overhang);
      if (overhang > kTileOverhangM) ++points_beyond_tile_;
    }
    const int ix = static_cast<int>(std::floor(xyh.x() * inv_cell));
    const int iy = static_cast<int>(std::floor(xyh.y() * inv_cell));
    const long long key = Key(FloorDiv(ix, kChunkShift), FloorDiv(iy, kChunkShift));
    if (chunk == nullptr || key != chunk_key) {
      chunk = &chunks_[key];
      chunk_key = key;
    }
    const int local = ((iy & kMask) << kChunkShift) | (ix & kMask);
    chunk->occupied.set(local);
    if (!std::isfinite(point.height_m) || point.observations < options_.min_observations) continue;
    if (chunk->depth_count.empty()) {
      chunk->depth_sum.assign(kChunkCellCount, 0.f);
      chunk->depth_count.assign(kChunkCellCount, 0);
    }
    if (chunk->depth_count[local] < std::numeric_limits<std::uint16_t>::max()) {
      chunk->depth_sum[local] -= point.height_m;
      ++chunk->depth_count[local];
    }
    if (point.height_m >= 0.f) {
      const int bx = static_cast<int>(std::floor(xyh.x() * inv_block));
      const int by = static_cast<int>(std::floor(xyh.y() * inv_block));
      auto [it, inserted] = noise_.try_emplace(Key(bx, by));
      if (inserted) it->second.fill(0u);
      ++it->second[NoiseBin(point.height_m, kNoiseBins)];
    }
    if (!(point.height_m < options_.depth_threshold_m)) continue;
    auto [it, inserted] = chunk->cells.try_emplace(local);
    if (inserted) {
      ++chunk->open_cells;
      ++memory_.cells;
    }
    Cell& cell = it->second;
    ++cell.num_points;
    cell.sum_depth += -point.height_m;
    cell.sum_position += point.position_in_map;
  }
}

void DamageDetector::Consume(const std::vector<MapPoint>& points) {
  early_ = false;
  AddPoints(points, nullptr);
  UpdateMemory();
}

void DamageDetector::ConsumeTile(const MapTile& tile, const std::vector<MapPoint>& points) {
  // Early decisions need every point to come from a tile of one grid in the detector's own
  // ground frame.
  if (early_ && (!(tile.size_m > 0.0) || tile.ground_from_map != ground_from_map_ ||
                 (tile_size_m_ > 0.0 && tile.size_m != tile_size_m_))) {
    early_ = false;
  }
  AddPoints(points, early_ ? &tile : nullptr);
  if (early_) {
    tile_size_m_ = tile.size_m;
    emitted_.insert(Key(tile.x, tile.y));
    CloseAndRelease(tile);
  }
  UpdateMemory();
}

void DamageDetector::UpdateMemory() {
  memory_.chunks = chunks_.size();
  memory_.noise_blocks = noise_.size();
  memory_.max_cells = std::max(memory_.max_cells, memory_.cells);
  memory_.max_chunks = std::max(memory_.max_chunks, memory_.chunks);
  memory_.max_noise_blocks = std::max(memory_.max_noise_blocks, memory_.noise_blocks);
}

const DamageDetector::Cell* DamageDetector::FindCell(int ix, int iy) const {
  constexpr int kMask = (1 << kChunkShift) - 1;
  const auto chunk = chunks_.find(Key(FloorDiv(ix, kChunkShift), FloorDiv(iy, kChunkShift)));
  if (chunk == chunks_.end()) return nullptr;
  const auto it = chunk->second.cells.find(((iy & kMask) << kChunkShift) | (ix & kMask));
  return it == chunk->second.cells.end() ? nullptr : &it->second;
}

bool DamageDetector::Occupied(int ix, int iy) const {
  constexpr int kMask = (1 << kChunkShift) - 1;
  auto it = chunks_.find(Key(FloorDiv(ix, kChunkShift), FloorDiv(iy, kChunkShift)));
  return it != chunks_.end() && it->second.occupied.test(((iy & kMask) << kChunkShift) | (ix & kMask));
}

bool DamageDetector::Interior(int ix, int iy) const {
  if (options_.border_margin_m <= 0.0) return true;
  const double cell = options_.cell_size_m;
  const double near = options_.border_margin_m;
  const double far = near + options_.enclosure_reach_m;
  const double step = cell;
  const double cx = (ix + 0.5) * cell, cy = (iy + 0.5) * cell;
  for (int k = 0; k < 8; ++k) {
    const double ux = std::cos(k * M_PI / 4.0), uy = std::sin(k * M_PI / 4.0);
    bool found = false;
    for (double r = near; r <= far + 1e-9 && !found; r += step) {
      found = Occupied(static_cast<int>(std::floor((cx + r * ux) / cell)),
                       static_cast<int>(std::floor((cy + r * uy) / cell)));
    }
    if (!found) return false;
  }
  return true;
}

double DamageDetector::NoiseSigma(const Eigen::Vector2d& ground_xy) const {
  const int bx = static_cast<int>(std::floor(ground_xy.x() / options_.noise_block_m));
  const int by = static_cast<int>(std::floor(ground_xy.y() / options_.noise_block_m));
  Histogram sum;
  sum.fill(0u);
  long long total = 0;
  for (int dy = -1; dy <= 1; ++dy) {
    for (int dx = -1; dx <= 1; ++dx) {
      auto it = noise_.find(Key(bx + dx, by + dy));
      if (it == noise_.end()) continue;
      for (int k = 0; k < kNoiseBins; ++k) {
        sum[k] += it->second[k];
        total += it->second[k];
      }
    }
  }
  if (total < kMinNoiseSamples) return std::numeric_limits<double>::quiet_NaN();
  // The median of h over h >= 0: for a symmetric error about the fitted road it is the
  // 75th percentile of h, i.e. 0.674 sigma; depressions (h < 0) cannot inflate it.
  const double half = 0.5 * static_cast<double>(total);
  double below = 0.0;
  for (int k = 0; k < kNoiseBins; ++k) {
    if (below + sum[k] >= half) {
      const double t = sum[k] > 0 ? (half - below) / sum[k] : 0.0;
      const double lo = BinLower(k, kNoiseBins), hi = BinUpper(k, kNoiseBins);
      const double median = k == 0 ? t * hi : lo * std::pow(hi / lo, t);
      return 1.4826 * median;
    }
    below += sum[k];
  }
  return 1.4826 * BinUpper(kNoiseBins - 1, kNoiseBins);
}

std::vector<DamageDetector::CellIndex> DamageDetector::Region(const CellIndex& seed) const {
  std::vector<CellIndex> region{seed};
  std::unordered_set<long long> seen{Key(seed.second, seed.first)};
  for (size_t k = 0; k < region.size(); ++k) {
    const auto [iy, ix] = region[k];
    for (int dy = -1; dy <= 1; ++dy) {
      for (int dx = -1; dx <= 1; ++dx) {
        const Cell* cell = FindCell(ix + dx, iy + dy);
        if (cell != nullptr && !cell->decided && seen.insert(Key(ix + dx, iy + dy)).second) {
          region.emplace_back(iy + dy, ix + dx);
        }
      }
    }
  }
  return region;
}

bool DamageDetector::Evaluate(const std::vector<CellIndex>& region, DamageStats* counts,
                              DamageCandidate* out) const {
  const double cell_area = options_.cell_size_m * options_.cell_size_m;
  const Eigen::Matrix3d map_from_ground = ground_from_map_.transpose();
  ++counts->regions;
  const double area = region.size() * cell_area;
  if (area < options_.min_area_m2) {
    ++counts->rejected_small;
    return false;
  }
  // Enclosure: enough of the region lies inside the map.
  int interior = 0;
  for (const auto& [iy, ix] : region) interior += Interior(ix, iy) ? 1 : 0;
  if (interior * cell_area < options_.min_area_m2) {
    ++counts->rejected_border;
    return false;
  }

  DamageCandidate candidate;
  candidate.area_m2 = area;
  double sum_depth = 0.0;
  Eigen::Vector3d sum_position = Eigen::Vector3d::Zero();
  std::vector<cv::Point> corners;
  for (const auto& [iy, ix] : region) {
    const Cell& cell = *FindCell(ix, iy);
    candidate.num_points += cell.num_points;
    sum_depth += cell.sum_depth;
    sum_position += cell.sum_position;
    for (int cy = 0; cy <= 1; ++cy) {
      for (int cx = 0; cx <= 1; ++cx) corners.emplace_back(ix + cx, iy + cy);
    }
  }
  candidate.mean_depth_m = sum_depth / candidate.num_points;
  candidate.centre_in_map = sum_position / candidate.num_points;
  const std::vector<std::pair<int, int>> disc_offsets = DiscOffsets(
      static_cast<int>(std::floor(options_.max_depth_radius_m / options_.cell_size_m)));
  candidate.max_depth_m = 0.0;
  std::vector<double> disc_depth;  // per region cell, in region order
  disc_depth.reserve(region.size());
  for (const auto& [iy, ix] : region) {
    double sum = 0.0;
    int count = 0;
    for (const auto& [dx, dy] : disc_offsets) {
      const Cell* cell = FindCell(ix + dx, iy + dy);
      if (cell == nullptr) continue;
      sum += cell->sum_depth / cell->num_points;
      ++count;
    }
    disc_depth.push_back(sum / count);
    candidate.max_depth_m = std::max(candidate.max_depth_m, disc_depth.back());
  }
  // Significance against the local noise.
  const Eigen::Vector3d centre_xyh = ground_from_map_ * candidate.centre_in_map;
  if (released_any_) {
    // Blocks were released only where no undecided cell lay within reach_m_, so the noise
    // estimate is the whole-map one when each block read lies within reach_m_ of some cell
    // of the region (always, unless the region is metres across around a hole).
    const double block = options_.noise_block_m, cell = options_.cell_size_m;
    const int bx = static_cast<int>(std::floor(centre_xyh.x() / block));
    const int by = static_cast<int>(std::floor(centre_xyh.y() / block));
    bool near_all = true;
    for (int dy = -1; dy <= 1 && near_all; ++dy) {
      for (int dx = -1; dx <= 1 && near_all; ++dx) {
        const double x0 = (bx + dx) * block, y0 = (by + dy) * block;
        bool near = false;
        for (const auto& [iy, ix] : region) {
          const double gap_x = std::max({0.0, x0 - (ix + 1) * cell, ix * cell - (x0 + block)});
          const double gap_y = std::max({0.0, y0 - (iy + 1) * cell, iy * cell - (y0 + block)});
          if (std::max(gap_x, gap_y) <= reach_m_) {
            near = true;
            break;
          }
        }
        near_all = near;
      }
    }
    if (!near_all) ++counts->far_noise_regions;
  }
  candidate.noise_sigma_m = NoiseSigma(centre_xyh.head<2>());
  if (!(candidate.mean_depth_m >= options_.min_mean_depth_sigmas * candidate.noise_sigma_m &&
        candidate.max_depth_m >= options_.min_max_depth_sigmas * candidate.noise_sigma_m)) {
    ++counts->rejected_noise;  // also when there is no noise estimate (NaN): no road around
    return false;
  }
  candidate.significance = candidate.mean_depth_m / std::max(candidate.noise_sigma_m, 1e-6);
  // The tests above use the raw maximum (their thresholds were set on it); the reported max
  // depth has the noise's own maximum taken off, but is never below the mean depth.
  const RoadComparison road = CompareWithRoad(region, disc_depth, candidate.max_depth_m);
  candidate.rim_area_m2 = road.rim_area_m2;
  if (options_.subtract_noise_maximum && std::isfinite(road.noise_maximum_m)) {
    candidate.max_depth_noise_m = road.noise_maximum_m;
    candidate.max_depth_m =
        std::max(candidate.max_depth_m - road.noise_maximum_m, candidate.mean_depth_m);
  }

  std::vector<cv::Point> hull;
  cv::convexHull(corners, hull, /*clockwise=*/false);
  const double centre_h = (ground_from_map_ * candidate.centre_in_map).z();
  // OpenCV's orientation is for a y-down image; our y is north, so reverse if needed to
  // keep counter-clockwise seen from above (RFC 7946 exterior rings).
  double signed_area = 0.0;
  for (size_t i = 0; i < hull.size(); ++i) {
    const cv::Point& a = hull[i];
    const cv::Point& b = hull[(i + 1) % hull.size()];
    signed_area += static_cast<double>(a.x) * b.y - static_cast<double>(b.x) * a.y;
  }
  if (signed_area < 0.0) std::reverse(hull.begin(), hull.end());
  for (const cv::Point& corner : hull) {
    const Eigen::Vector3d xyh(corner.x * options_.cell_size_m, corner.y * options_.cell_size_m,
                              centre_h);
    candidate.polygon_in_map.push_back(map_from_ground * xyh);
  }
  *out = std::move(candidate);
  return true;
}

DamageDetector::RoadComparison DamageDetector::CompareWithRoad(
    const std::vector<CellIndex>& region, const std::vector<double>& disc_depth,
    double raw_max_depth) const {
  constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
  RoadComparison result;
  constexpr int kMask = (1 << kChunkShift) - 1;
  constexpr int kMinSigmaSamples = 30;
  constexpr double kMinDiscCoverage = 0.75;  // a road disc mean needs this share of its cells
  constexpr double kMinCopyCoverage = 0.9;   // a copy needs road disc means on this share
  const double cell = options_.cell_size_m;
  const int disc = static_cast<int>(std::floor(options_.max_depth_radius_m / cell));
  const std::vector<std::pair<int, int>> disc_offsets = DiscOffsets(disc);
  const int min_disc_cells =
      static_cast<int>(std::ceil(kMinDiscCoverage * static_cast<double>(disc_offsets.size())));
  // Copies keep their discs off the region's discs.
  const int grow = std::max(1, 2 * disc);
  // Every cell read (a copy's or a sample's disc) lies within reach_m_ of a region cell, so
  // that the early decisions read what a whole-map detector would.
  const int max_shift =
      static_cast<int>(std::floor((reach_m_ - options_.max_depth_radius_m) / cell)) - 1;
  if (max_shift < 2) return result;

  // A local window over the region's box and everything within max_shift + disc of it.
  int x0 = region.front().second, x1 = x0, y0 = region.front().first, y1 = y0;
  for (const auto& [iy, ix] : region) {
    x0 = std::min(x0, ix);
    x1 = std::max(x1, ix);
    y0 = std::min(y0, iy);
    y1 = std::max(y1, iy);
  }
  const int margin = max_shift + disc + 1;
  const int wx0 = x0 - margin, wy0 = y0 - margin;
  const int nx = x1 - x0 + 1 + 2 * margin, ny = y1 - y0 + 1 + 2 * margin;
  const auto at = [nx, wx0, wy0](int ix, int iy) { return (iy - wy0) * nx + (ix - wx0); };
  std::vector<double> cell_depth(static_cast<size_t>(nx) * ny, kNaN);
  for (int iy = wy0; iy < wy0 + ny; ++iy) {
    for (int ix = wx0; ix < wx0 + nx; ++ix) {
      const auto chunk = chunks_.find(Key(FloorDiv(ix, kChunkShift), FloorDiv(iy, kChunkShift)));
      if (chunk == chunks_.end() || chunk->second.depth_count.empty()) continue;
      const int local = ((iy & kMask) << kChunkShift) | (ix & kMask);
      const int count = chunk->second.depth_count[local];
      if (count > 0) cell_depth[at(ix, iy)] = chunk->second.depth_sum[local] / count;
    }
  }
  std::vector<char> near_region(cell_depth.size(), 0);
  for (const auto& [iy, ix] : region) {
    for (int dy = -grow; dy <= grow; ++dy) {
      for (int dx = -grow; dx <= grow; ++dx) near_region[at(ix + dx, iy + dy)] = 1;
    }
  }
  // The road's disc means: the max depth's statistic over all points instead of the depressed.
  const auto road_disc = [&](int ix, int iy) {
    double sum = 0.0;
    int count = 0;
    for (const auto& [dx, dy] : disc_offsets) {
      const double d = cell_depth[at(ix + dx, iy + dy)];
      if (std::isnan(d)) continue;
      sum += d;
      ++count;
    }
    return count >= min_disc_cells ? sum / count : kNaN;
  };

  // The disc-level noise sigma on the road around the deepest cell.
  size_t peak = 0;
  while (disc_depth[peak] < raw_max_depth) ++peak;
  const auto [peak_y, peak_x] = region[peak];
  std::vector<double> samples;
  for (int dy = -max_shift; dy <= max_shift; ++dy) {
    for (int dx = -max_shift; dx <= max_shift; ++dx) {
      if (dx * dx + dy * dy > max_shift * max_shift) continue;
      if (near_region[at(peak_x + dx, peak_y + dy)]) continue;
      const double d = road_disc(peak_x + dx, peak_y + dy);
      if (!std::isnan(d)) samples.push_back(d);
    }
  }
  if (static_cast<int>(samples.size()) < kMinSigmaSamples) return result;
  const double sigma = RobustSigma(std::move(samples));

  // The rim: breadth-first from the region's cells over the cells deeper than kRimSigmas
  // sigma, each kept within max_shift of the region cell it was reached from (the reach).
  {
    std::vector<int> origin(cell_depth.size(), -1);  // index into `region`
    std::vector<CellIndex> rim(region);
    for (size_t i = 0; i < region.size(); ++i) {
      origin[at(region[i].second, region[i].first)] = static_cast<int>(i);
    }
    for (size_t k = 0; k < rim.size(); ++k) {
      const auto [iy, ix] = rim[k];
      const int from = origin[at(ix, iy)];
      const auto [oy, ox] = region[from];
      for (int dy = -1; dy <= 1; ++dy) {
        for (int dx = -1; dx <= 1; ++dx) {
          const int cx = ix + dx, cy = iy + dy;
          if (origin[at(cx, cy)] >= 0) continue;
          if ((cx - ox) * (cx - ox) + (cy - oy) * (cy - oy) > max_shift * max_shift) continue;
          const double d = road_disc(cx, cy);
          if (!(d > kRimSigmas * sigma)) continue;  // also NaN
          origin[at(cx, cy)] = from;
          rim.emplace_back(cy, cx);
        }
      }
    }
    result.rim_area_m2 = static_cast<double>(rim.size()) * cell * cell;
  }

  // The floor: the cells that compete for the maximum.
  std::vector<CellIndex> competing;
  int fx0 = x1, fx1 = x0, fy0 = y1, fy1 = y0;
  for (size_t i = 0; i < region.size(); ++i) {
    if (disc_depth[i] < raw_max_depth - kFloorSigmas * sigma) continue;
    competing.push_back(region[i]);
    fx0 = std::min(fx0, region[i].second);
    fx1 = std::max(fx1, region[i].second);
    fy0 = std::min(fy0, region[i].first);
    fy1 = std::max(fy1, region[i].first);
  }
  // Copies on a lattice of half the floor's extent (overlapping copies are still unbiased).
  const int step = std::max(2, (std::max(fx1 - fx0, fy1 - fy0) + 1) / 2);
  const int steps = max_shift / step;
  double sum_maxima = 0.0;
  int copies = 0;
  for (int ky = -steps; ky <= steps; ++ky) {
    for (int kx = -steps; kx <= steps; ++kx) {
      const int sx = kx * step, sy = ky * step;
      if ((kx == 0 && ky == 0) || sx * sx + sy * sy > max_shift * max_shift) continue;
      double maximum = -std::numeric_limits<double>::infinity();
      int covered = 0;
      bool on_road = true;
      for (const auto& [iy, ix] : competing) {
        if (near_region[at(ix + sx, iy + sy)]) {
          on_road = false;
          break;
        }
        const double d = road_disc(ix + sx, iy + sy);
        if (std::isnan(d)) continue;
        maximum = std::max(maximum, d);
        ++covered;
      }
      if (!on_road || covered < kMinCopyCoverage * static_cast<double>(competing.size())) continue;
      sum_maxima += maximum;
      ++copies;
    }
  }
  if (copies >= kMinNoiseCopies) result.noise_maximum_m = sum_maxima / copies;
  return result;
}

bool DamageDetector::Final(double x0, double y0, double x1, double y1, double reach_m) const {
  if (!early_ || !(tile_size_m_ > 0.0)) return false;
  // A tile not yet emitted puts its points within kTileOverhangM of its square.
  const double r = reach_m + kTileOverhangM;
  const int kx0 = static_cast<int>(std::floor((x0 - r) / tile_size_m_));
  const int kx1 = static_cast<int>(std::floor((x1 + r) / tile_size_m_));
  const int ky0 = static_cast<int>(std::floor((y0 - r) / tile_size_m_));
  const int ky1 = static_cast<int>(std::floor((y1 + r) / tile_size_m_));
  for (int ky = ky0; ky <= ky1; ++ky) {
    for (int kx = kx0; kx <= kx1; ++kx) {
      if (!emitted_.count(Key(kx, ky))) return false;
    }
  }
  return true;
}

void DamageDetector::CloseAndRelease(const MapTile& tile) {
  constexpr int kChunkCells = 1 << kChunkShift;
  constexpr int kMask = kChunkCells - 1;
  const double cell = options_.cell_size_m;
  const double chunk_m = kChunkCells * cell;
  const auto chunk_of = [](long long key) {
    return std::make_pair(static_cast<int>(static_cast<unsigned int>(key & 0xffffffffLL)),
                          static_cast<int>(key >> 32));
  };
  // Only regions near this tile can have become final with it (a region metres across whose
  // cells are all far from it is decided later, at the latest by Candidates). One chunk more
  // on each side: Final takes closed boxes, which touch a tile at its border.
  const double margin = reach_m_ + kTileOverhangM;
  const int cx0 = static_cast<int>(std::floor((tile.x * tile.size_m - margin) / chunk_m)) - 1;
  const int cx1 = static_cast<int>(std::floor(((tile.x + 1) * tile.size_m + margin) / chunk_m)) + 1;
  const int cy0 = static_cast<int>(std::floor((tile.y * tile.size_m - margin) / chunk_m)) - 1;
  const int cy1 = static_cast<int>(std::floor(((tile.y + 1) * tile.size_m + margin) / chunk_m)) + 1;
  std::unordered_set<long long> visited;
  for (int cy = cy0; cy <= cy1; ++cy) {
    for (int cx = cx0; cx <= cx1; ++cx) {
      const auto chunk = chunks_.find(Key(cx, cy));
      if (chunk == chunks_.end() || chunk->second.open_cells == 0) continue;
      std::vector<CellIndex> starts;
      for (const auto& [local, c] : chunk->second.cells) {
        if (!c.decided) starts.emplace_back(cy * kChunkCells + (local >> kChunkShift),
                                            cx * kChunkCells + (local & kMask));
      }
      for (const CellIndex& start : starts) {
        if (visited.count(Key(start.second, start.first))) continue;
        std::vector<CellIndex> region = Region(start);
        CellIndex lowest = region.front();
        int x0 = lowest.second, x1 = x0, y0 = lowest.first, y1 = y0;
        for (const CellIndex& c : region) {
          visited.insert(Key(c.second, c.first));
          lowest = std::min(lowest, c);
          x0 = std::min(x0, c.second);
          x1 = std::max(x1, c.second);
          y0 = std::min(y0, c.first);
          y1 = std::max(y1, c.first);
        }
        if (!Final(x0 * cell, y0 * cell, (x1 + 1) * cell, (y1 + 1) * cell, reach_m_)) continue;
        // The sums run in the breadth-first order from the region's lowest cell, as when
        // the whole map is examined at once.
        if (!(lowest == start)) region = Region(lowest);
        DamageCandidate candidate;
        if (Evaluate(region, &decided_stats_, &candidate)) decided_.push_back({lowest, std::move(candidate)});
        ++decided_stats_.closed_early;
        for (const auto& [iy, ix] : region) {
          auto& owner = chunks_.at(Key(FloorDiv(ix, kChunkShift), FloorDiv(iy, kChunkShift)));
          owner.cells.at(((iy & kMask) << kChunkShift) | (ix & kMask)).decided = true;
          --owner.open_cells;
        }
      }
    }
  }
  // Release what no undecided region (they lie near undecided cells) and no future point
  // (they lie near tiles not yet emitted) can reach.
  const auto no_open_cells_near = [&](double x0, double y0, double x1, double y1) {
    const int ax0 = static_cast<int>(std::floor((x0 - reach_m_) / chunk_m));
    const int ax1 = static_cast<int>(std::floor((x1 + reach_m_) / chunk_m));
    const int ay0 = static_cast<int>(std::floor((y0 - reach_m_) / chunk_m));
    const int ay1 = static_cast<int>(std::floor((y1 + reach_m_) / chunk_m));
    for (int ay = ay0; ay <= ay1; ++ay) {
      for (int ax = ax0; ax <= ax1; ++ax) {
        const auto it = chunks_.find(Key(ax, ay));
        if (it != chunks_.end() && it->second.open_cells > 0) return false;
      }
    }
    return true;
  };
  std::vector<long long> release;
  for (const auto& [key, chunk] : chunks_) {
    const auto [cx, cy] = chunk_of(key);
    const double x0 = cx * chunk_m, y0 = cy * chunk_m;
    if (chunk.open_cells == 0 && Final(x0, y0, x0 + chunk_m, y0 + chunk_m, reach_m_) &&
        no_open_cells_near(x0, y0, x0 + chunk_m, y0 + chunk_m)) {
      release.push_back(key);
    }
  }
  const double block = options_.noise_block_m;
  std::vector<long long> release_noise;
  for (const auto& [key, histogram] : noise_) {
    const auto [bx, by] = chunk_of(key);
    const double x0 = bx * block, y0 = by * block;
    if (Final(x0, y0, x0 + block, y0 + block, reach_m_) &&
        no_open_cells_near(x0, y0, x0 + block, y0 + block)) {
      release_noise.push_back(key);
    }
  }
  for (const long long key : release) {
    auto it = chunks_.find(key);
    memory_.cells -= it->second.cells.size();
    chunks_.erase(it);
  }
  for (const long long key : release_noise) noise_.erase(key);
  if (!release.empty() || !release_noise.empty()) released_any_ = true;
}

std::vector<DamageCandidate> DamageDetector::Candidates(DamageStats* stats) const {
  DamageStats counts = decided_stats_;
  std::vector<Decided> all = decided_;
  // The regions not decided yet, seeded in (y, x) order so that each starts at its lowest cell.
  constexpr int kChunkCells = 1 << kChunkShift;
  constexpr int kMask = kChunkCells - 1;
  std::vector<CellIndex> open;
  for (const auto& [key, chunk] : chunks_) {
    if (chunk.open_cells == 0) continue;
    const int cx = static_cast<int>(static_cast<unsigned int>(key & 0xffffffffLL));
    const int cy = static_cast<int>(key >> 32);
    for (const auto& [local, cell] : chunk.cells) {
      if (!cell.decided) open.emplace_back(cy * kChunkCells + (local >> kChunkShift),
                                           cx * kChunkCells + (local & kMask));
    }
  }
  std::sort(open.begin(), open.end());
  std::unordered_set<long long> seen;
  for (const CellIndex& seed : open) {
    if (seen.count(Key(seed.second, seed.first))) continue;
    const std::vector<CellIndex> region = Region(seed);
    for (const CellIndex& c : region) seen.insert(Key(c.second, c.first));
    DamageCandidate candidate;
    if (Evaluate(region, &counts, &candidate)) all.push_back({seed, std::move(candidate)});
  }
  // Numbered in (y, x) order of the regions' lowest cells, as if examined all at once.
  std::sort(all.begin(), all.end(),
            [](const Decided& a, const Decided& b) { return a.seed < b.seed; });
  std::vector<DamageCandidate> candidates;
  candidates.reserve(all.size());
  for (Decided& d : all) {
    d.candidate.id = static_cast<int>(candidates.size()) + 1;
    candidates.push_back(std::move(d.candidate));
  }
  counts.candidates = static_cast<int>(candidates.size());
  counts.points_beyond_tile = points_beyond_tile_;
  counts.max_tile_overhang_m = std::isfinite(max_tile_overhang_m_) ? max_tile_overhang_m_ : 0.0;
  if (stats) *stats = counts;
  return candidates;
}

namespace {

// A CSV field: the number in the stream's current format, or empty for NaN (not estimated).
struct OptionalNumber {
  explicit OptionalNumber(double v) : value(v) {}
  double value;
};
std::ostream& operator<<(std::ostream& out, const OptionalNumber& number) {
  if (!std::isnan(number.value)) out << number.value;
  return out;
}

std::string PolygonWkt(const DamageCandidate& candidate, const MapToGeodetic& to_geodetic) {
  std::ostringstream wkt;
  wkt << std::setprecision(12) << "POLYGON((";
  for (size_t i = 0; i <= candidate.polygon_in_map.size(); ++i) {
    const Eigen::Vector3d& p = candidate.polygon_in_map[i % candidate.polygon_in_map.size()];
    if (i > 0) wkt << ", ";
    if (to_geodetic) {
      const GeodeticPoint g = to_geodetic(p);
      wkt << g.longitude_deg << " " << g.latitude_deg;
    } else {
      wkt << p.x() << " " << p.y();
    }
  }
  wkt << "))";
  return wkt.str();
}

}  // namespace

void WriteDamageCsv(const std::string& path, const std::vector<DamageCandidate>& candidates,
                    const MapToGeodetic& to_geodetic) {
  std::ostringstream csv;
  csv << "id,centre_latitude_deg,centre_longitude_deg,centre_x_m,centre_y_m,centre_z_m,area_m2,"
         "rim_area_m2,max_depth_m,max_depth_noise_m,mean_depth_m,num_points,noise_sigma_m,"
         "significance,polygon_wkt\n";
  for (const DamageCandidate& c : candidates) {
    csv << c.id << ",";
    if (to_geodetic) {
      const GeodeticPoint g = to_geodetic(c.centre_in_map);
      csv << std::setprecision(11) << g.latitude_deg << "," << g.longitude_deg << ",";
    } else {
      csv << ",,";
    }
    csv << std::fixed << std::setprecision(4) << c.centre_in_map.x() << "," << c.centre_in_map.y()
        << "," << c.centre_in_map.z() << "," << std::setprecision(5) << c.area_m2 << ","
        << OptionalNumber(c.rim_area_m2) << "," << c.max_depth_m << ","
        << OptionalNumber(c.max_depth_noise_m) << "," << c.mean_depth_m
        << "," << c.num_points << "," << c.noise_sigma_m
        << "," << std::setprecision(2) << c.significance << ",\""
        << std::defaultfloat << PolygonWkt(c, to_geodetic) << "\"\n";
  }
  WriteFileAtomically(path, csv.str());
}

void WriteDamageGeoJson(const std::string& path, const std::vector<DamageCandidate>& candidates,
                        const MapToGeodetic& to_geodetic) {
  if (!to_geodetic) {
    throw std::invalid_argument(path + ": GeoJSON needs a georeferenced map (WGS84 lon/lat)");
  }
  nlohmann::ordered_json features = nlohmann::ordered_json::array();
  for (const DamageCandidate& c : candidates) {
    nlohmann::ordered_json ring = nlohmann::ordered_json::array();
    for (size_t i = 0; i <= c.polygon_in_map.size(); ++i) {
      const GeodeticPoint g = to_geodetic(c.polygon_in_map[i % c.polygon_in_map.size()]);
      ring.push_back({g.longitude_deg, g.latitude_deg});
    }
    const GeodeticPoint centre = to_geodetic(c.centre_in_map);
    nlohmann::ordered_json properties;
    properties["id"] = c.id;
    properties["centre_latitude_deg"] = centre.latitude_deg;
    properties["centre_longitude_deg"] = centre.longitude_deg;
    properties["area_m2"] = c.area_m2;
    properties["rim_area_m2"] = std::isnan(c.rim_area_m2) ? nlohmann::ordered_json(nullptr)
                                                          : nlohmann::ordered_json(c.rim_area_m2);
    properties["max_depth_m"] = c.max_depth_m;
    properties["max_depth_noise_m"] = std::isnan(c.max_depth_noise_m)
                                          ? nlohmann::ordered_json(nullptr)
                                          : nlohmann::ordered_json(c.max_depth_noise_m);
    properties["mean_depth_m"] = c.mean_depth_m;
    properties["num_points"] = c.num_points;
    properties["noise_sigma_m"] = c.noise_sigma_m;
    properties["significance"] = c.significance;
    nlohmann::ordered_json feature;
    feature["type"] = "Feature";
    feature["geometry"] = {{"type", "Polygon"}, {"coordinates", {ring}}};
    feature["properties"] = properties;
    features.push_back(feature);
  }
  nlohmann::ordered_json collection;
  collection["type"] = "FeatureCollection";
  collection["features"] = features;
  WriteJsonFile(path, collection);
}

}  // namespace pavemap
