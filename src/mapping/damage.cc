#include "mapping/damage.h"

#include <algorithm>
#include <cmath>
#include <iomanip>
#include <limits>
#include <map>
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

}  // namespace

DamageDetector::DamageDetector(const DamageOptions& options, const Eigen::Matrix3d& ground_from_map)
    : options_(options), ground_from_map_(ground_from_map) {
  options_.Check();
}

void DamageDetector::Consume(const std::vector<MapPoint>& points) {
  const double inv_cell = 1.0 / options_.cell_size_m;
  const double inv_block = 1.0 / options_.noise_block_m;
  constexpr int kMask = (1 << kChunkShift) - 1;
  for (const MapPoint& point : points) {
    const Eigen::Vector3d xyh = ground_from_map_ * point.position_in_map;
    const int ix = static_cast<int>(std::floor(xyh.x() * inv_cell));
    const int iy = static_cast<int>(std::floor(xyh.y() * inv_cell));
    occupied_[Key(FloorDiv(ix, kChunkShift), FloorDiv(iy, kChunkShift))].set(
        ((iy & kMask) << kChunkShift) | (ix & kMask));
    if (!std::isfinite(point.height_m) || point.observations < options_.min_observations) continue;
    if (point.height_m >= 0.f) {
      const int bx = static_cast<int>(std::floor(xyh.x() * inv_block));
      const int by = static_cast<int>(std::floor(xyh.y() * inv_block));
      auto [it, inserted] = noise_.try_emplace(Key(bx, by));
      if (inserted) it->second.fill(0u);
      ++it->second[NoiseBin(point.height_m, kNoiseBins)];
    }
    if (!(point.height_m < options_.depth_threshold_m)) continue;
    Cell& cell = cells_[Key(ix, iy)];
    ++cell.num_points;
    cell.sum_depth += -point.height_m;
    cell.sum_position += point.position_in_map;
  }
}

bool DamageDetector::Occupied(int ix, int iy) const {
  constexpr int kMask = (1 << kChunkShift) - 1;
  auto it = occupied_.find(Key(FloorDiv(ix, kChunkShift), FloorDiv(iy, kChunkShift)));
  return it != occupied_.end() && it->second.test(((iy & kMask) << kChunkShift) | (ix & kMask));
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

std::vector<DamageCandidate> DamageDetector::Candidates(DamageStats* stats) const {
  DamageStats counts;
  // Cells in (y, x) order so that region numbering does not depend on hashing.
  std::map<std::pair<int, int>, const Cell*> ordered;
  for (const auto& [key, cell] : cells_) {
    const int iy = static_cast<int>(key >> 32);
    const int ix = static_cast<int>(static_cast<unsigned int>(key & 0xffffffffLL));
    ordered.emplace(std::make_pair(iy, ix), &cell);
  }
  std::map<std::pair<int, int>, int> region_of;
  const double cell_area = options_.cell_size_m * options_.cell_size_m;
  const Eigen::Matrix3d map_from_ground = ground_from_map_.transpose();
  std::vector<DamageCandidate> candidates;
  for (const auto& [seed, seed_cell] : ordered) {
    if (region_of.count(seed)) continue;
    std::vector<std::pair<int, int>> region{seed};
    region_of[seed] = 1;
    for (size_t k = 0; k < region.size(); ++k) {
      const auto [iy, ix] = region[k];
      for (int dy = -1; dy <= 1; ++dy) {
        for (int dx = -1; dx <= 1; ++dx) {
          const std::pair<int, int> next(iy + dy, ix + dx);
          if (ordered.count(next) && !region_of.count(next)) {
            region_of[next] = 1;
            region.push_back(next);
          }
        }
      }
    }
    ++counts.regions;
    const double area = region.size() * cell_area;
    if (area < options_.min_area_m2) {
      ++counts.rejected_small;
      continue;
    }
    // Enclosure: enough of the region lies inside the map.
    int interior = 0;
    for (const auto& [iy, ix] : region) interior += Interior(ix, iy) ? 1 : 0;
    if (interior * cell_area < options_.min_area_m2) {
      ++counts.rejected_border;
      continue;
    }

    DamageCandidate candidate;
    candidate.area_m2 = area;
    double sum_depth = 0.0;
    Eigen::Vector3d sum_position = Eigen::Vector3d::Zero();
    std::vector<cv::Point> corners;
    for (const auto& [iy, ix] : region) {
      const Cell& cell = *ordered.at({iy, ix});
      candidate.num_points += cell.num_points;
      sum_depth += cell.sum_depth;
      sum_position += cell.sum_position;
      for (int cy = 0; cy <= 1; ++cy) {
        for (int cx = 0; cx <= 1; ++cx) corners.emplace_back(ix + cx, iy + cy);
      }
    }
    candidate.mean_depth_m = sum_depth / candidate.num_points;
    candidate.centre_in_map = sum_position / candidate.num_points;
    const int reach = static_cast<int>(std::floor(options_.max_depth_radius_m / options_.cell_size_m));
    candidate.max_depth_m = 0.0;
    for (const auto& [iy, ix] : region) {
      double sum = 0.0;
      int count = 0;
      for (int dy = -reach; dy <= reach; ++dy) {
        for (int dx = -reach; dx <= reach; ++dx) {
          if (dx * dx + dy * dy > reach * reach) continue;
          auto it = ordered.find({iy + dy, ix + dx});
          if (it == ordered.end()) continue;
          sum += it->second->sum_depth / it->second->num_points;
          ++count;
        }
      }
      candidate.max_depth_m = std::max(candidate.max_depth_m, sum / count);
    }
    // Significance against the local noise.
    const Eigen::Vector3d centre_xyh = ground_from_map_ * candidate.centre_in_map;
    candidate.noise_sigma_m = NoiseSigma(centre_xyh.head<2>());
    if (!(candidate.mean_depth_m >= options_.min_mean_depth_sigmas * candidate.noise_sigma_m &&
          candidate.max_depth_m >= options_.min_max_depth_sigmas * candidate.noise_sigma_m)) {
      ++counts.rejected_noise;  // also when there is no noise estimate (NaN): no road around
      continue;
    }
    candidate.significance = candidate.mean_depth_m / std::max(candidate.noise_sigma_m, 1e-6);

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
    candidate.id = static_cast<int>(candidates.size()) + 1;
    candidates.push_back(std::move(candidate));
  }
  counts.candidates = static_cast<int>(candidates.size());
  if (stats) *stats = counts;
  return candidates;
}

namespace {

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
         "max_depth_m,mean_depth_m,num_points,noise_sigma_m,significance,polygon_wkt\n";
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
        << c.max_depth_m << "," << c.mean_depth_m << "," << c.num_points << "," << c.noise_sigma_m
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
    properties["max_depth_m"] = c.max_depth_m;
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
