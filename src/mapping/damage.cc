#include "mapping/damage.h"

#include <algorithm>
#include <cmath>
#include <iomanip>
#include <map>
#include <nlohmann/json.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>
#include <stdexcept>

#include "io/atomic_write.h"
#include "io/json_file.h"

namespace pavemap {

DamageDetector::DamageDetector(const DamageOptions& options, const Eigen::Matrix3d& ground_from_map)
    : options_(options), ground_from_map_(ground_from_map) {
  options_.Check();
}

void DamageDetector::Consume(const std::vector<MapPoint>& points) {
  const double inv_cell = 1.0 / options_.cell_size_m;
  for (const MapPoint& point : points) {
    if (!(point.height_m < options_.depth_threshold_m)) continue;
    if (point.observations < options_.min_observations) continue;
    const Eigen::Vector3d xyh = ground_from_map_ * point.position_in_map;
    const int ix = static_cast<int>(std::floor(xyh.x() * inv_cell));
    const int iy = static_cast<int>(std::floor(xyh.y() * inv_cell));
    Cell& cell = cells_[Key(ix, iy)];
    ++cell.num_points;
    cell.sum_depth += -point.height_m;
    cell.sum_position += point.position_in_map;
  }
}

std::vector<DamageCandidate> DamageDetector::Candidates() const {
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
    const double area = region.size() * cell_area;
    if (area < options_.min_area_m2) continue;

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
         "max_depth_m,mean_depth_m,num_points,polygon_wkt\n";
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
        << c.max_depth_m << "," << c.mean_depth_m << "," << c.num_points << ",\""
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
