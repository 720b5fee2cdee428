#include "mapping/depth_fusion.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <set>
#include <stdexcept>
#include <opencv2/core/utility.hpp>
#include <pthread.h>
#include <string>

#include "core/timer.h"
#include "mapping/surface_fit.h"

namespace pavemap {
namespace {

// Weights are (kWeightSigma / sigma)^2, so that a pixel with a 1 cm vertical error weighs 1
// and the float sums of colour and normal stay well scaled.
constexpr double kWeightSigma = 0.01;

int FloorDiv(int a, int b) { return a >= 0 ? a / b : -((-a + b - 1) / b); }

// Active: integrating; retired: voxels extracted; processing: its final filtering/fit is
// running (possibly on the worker thread); processed: emitted, kept as context.
enum class TileState { kActive, kRetired, kProcessing, kProcessed };

}  // namespace

// A surface hypothesis of one cell: the running weighted sums of the observations that agree
// on its height. Several per cell only when views disagree (mismatches, moving objects).
struct DepthFusion::Hypothesis {
  double sum_w = 0.0;
  double sum_wp[3] = {0.0, 0.0, 0.0};
  double sum_wh = 0.0;   // heights relative to ref_h
  double sum_wh2 = 0.0;
  float ref_h = 0.f;
  float sum_wn[3] = {0.f, 0.f, 0.f};
  float sum_wc[3] = {0.f, 0.f, 0.f};  // r, g, b
  float sum_w_normal = 0.f;
  float sum_w_color = 0.f;
  float sum_area = 0.f;  // ground area the observing pixels cover, m^2
  int num_observations = 0;
  int views = 0;
  int last_keyframe = std::numeric_limits<int>::min();
  int next = -1;  // next hypothesis of the same cell

  double MeanHeight() const { return ref_h + sum_wh / sum_w; }
};

struct FusedVoxel {
  Eigen::Vector3d position_in_map;
  Eigen::Vector3f normal_in_map;
  bool has_normal = false;
  std::uint8_t rgb[3] = {0, 0, 0};
  float confidence = 0.f;
  float sigma_m = 0.f;  // standard deviation of the fused height
  int views = 0;
};

namespace {

// The hypotheses of one tile, in blocks of one size (4096, 416 kB) instead of one growing
// vector: a vector doubling to 10-30 MB per tile left up to half of it unused and, as tiles
// of different sizes came and went, holes in the heap that the process kept; equal blocks
// are reused from tile to tile.
template <typename T>
class BlockVector {
 public:
  T& operator[](int k) { return blocks_[k >> kShift][k & kMask]; }
  const T& operator[](int k) const { return blocks_[k >> kShift][k & kMask]; }
  int size() const { return size_; }
  void push_back(const T& value) {
    if ((size_ & kMask) == 0) blocks_.push_back(std::make_unique<T[]>(kBlock));
    (*this)[size_++] = value;
  }
  void clear() {
    blocks_.clear();
    blocks_.shrink_to_fit();
    size_ = 0;
  }

 private:
  static constexpr int kShift = 12;
  static constexpr int kBlock = 1 << kShift;
  static constexpr int kMask = kBlock - 1;
  std::vector<std::unique_ptr<T[]>> blocks_;
  int size_ = 0;
};

}  // namespace

struct DepthFusion::Tile {
  TileState state = TileState::kActive;
  long last_touched = 0;
  std::vector<int> heads;  // per cell: first hypothesis, -1 = none
  BlockVector<Hypothesis> hypotheses;
  std::vector<FusedVoxel> voxels;  // after retirement
};

Eigen::Matrix3d GroundFromMap(const Eigen::Vector3d& up_in_map) {
  if (!(up_in_map.norm() > 1e-9) || !up_in_map.allFinite()) {
    throw std::invalid_argument("GroundFromMap: up_in_map must be a finite non-zero vector");
  }
  const Eigen::Vector3d up = up_in_map.normalized();
  // x: the map's x axis made horizontal (east in ENU), unless up is nearly along it.
  const Eigen::Vector3d seed =
      std::abs(up.x()) < 0.9 ? Eigen::Vector3d::UnitX() : Eigen::Vector3d::UnitY();
  const Eigen::Vector3d x_axis = (seed - seed.dot(up) * up).normalized();
  const Eigen::Vector3d y_axis = up.cross(x_axis);
  Eigen::Matrix3d ground_from_map;
  ground_from_map.row(0) = x_axis.transpose();
  ground_from_map.row(1) = y_axis.transpose();
  ground_from_map.row(2) = up.transpose();
  return ground_from_map;
}

std::vector<char> StatisticalOutlierInliers(const std::vector<Eigen::Vector3d>& points,
                                            int mean_k, double stddev_mul, double grid_cell_m) {
  const int n = static_cast<int>(points.size());
  std::vector<char> keep(points.size(), 1);
  if (mean_k <= 0 || n <= mean_k + 1) return keep;
  if (!(grid_cell_m > 0.0)) throw std::invalid_argument("StatisticalOutlierInliers: grid cell must be > 0");
  // The cloud as PCL holds it (float), and its horizontal bounds.
  std::vector<float> xyz(3 * points.size());
  float min_x = std::numeric_limits<float>::infinity(), min_y = min_x;
  float max_x = -min_x, max_y = -min_x;
  for (int i = 0; i < n; ++i) {
    const float x = static_cast<float>(points[i].x()), y = static_cast<float>(points[i].y());
    xyz[3 * i] = x;
    xyz[3 * i + 1] = y;
    xyz[3 * i + 2] = static_cast<float>(points[i].z());
    if (!std::isfinite(x) || !std::isfinite(y) || !std::isfinite(xyz[3 * i + 2])) {
      throw std::invalid_argument("StatisticalOutlierInliers: non-finite point");
    }
    min_x = std::min(min_x, x);
    min_y = std::min(min_y, y);
    max_x = std::max(max_x, x);
    max_y = std::max(max_y, y);
  }
  // A sparse or wide cloud gets coarser cells, so the grid stays within a few cells per point.
  double cell = grid_cell_m;
  const double area = std::max(1e-12, (static_cast<double>(max_x) - min_x + cell) *
                                          (static_cast<double>(max_y) - min_y + cell));
  cell = std::max(cell, std::sqrt(area / (4.0 * n + 16.0)));
  const int nx = static_cast<int>((static_cast<double>(max_x) - min_x) / cell) + 1;
  const int ny = static_cast<int>((static_cast<double>(max_y) - min_y) / cell) + 1;
  const auto cell_x = [&](float x) {
    return std::min(nx - 1, static_cast<int>((static_cast<double>(x) - min_x) / cell));
  };
  const auto cell_y = [&](float y) {
    return std::min(ny - 1, static_cast<int>((static_cast<double>(y) - min_y) / cell));
  };
  // Points bucketed by cell (counting sort: start offsets, then indices in input order).
  std::vector<int> start(static_cast<size_t>(nx) * ny + 1, 0);
  std::vector<int> cell_of(points.size());
  for (int i = 0; i < n; ++i) {
    cell_of[i] = cell_y(xyz[3 * i + 1]) * nx + cell_x(xyz[3 * i]);
    ++start[cell_of[i] + 1];
  }
  for (size_t c = 1; c < start.size(); ++c) start[c] += start[c - 1];
  std::vector<int> fill(start.begin(), start.end() - 1);
  std::vector<int> bucketed(points.size());
  for (int i = 0; i < n; ++i) bucketed[fill[cell_of[i]]++] = i;

  const int k_total = mean_k + 1;  // as PCL: the query point itself is the first neighbour
  std::vector<float> best(k_total);
  std::vector<float> distances(points.size());
  for (int i = 0; i < n; ++i) {
    const float qx = xyz[3 * i], qy = xyz[3 * i + 1], qz = xyz[3 * i + 2];
    const int cx = cell_x(qx), cy = cell_y(qy);
    int count = 0;
    // Ascending squared distances, computed as FLANN's L2_Simple does (float, x then y then z).
    const auto visit = [&](int gx, int gy) {
      const int c = gy * nx + gx;
      for (int slot = start[c]; slot < start[c + 1]; ++slot) {
        const float* p = &xyz[3 * bucketed[slot]];
        const float dx = qx - p[0], dy = qy - p[1], dz = qz - p[2];
        float d = dx * dx;
        d += dy * dy;
        d += dz * dz;
        if (count == k_total && !(d < best[k_total - 1])) continue;
        int pos = count < k_total ? count++ : k_total - 1;
        while (pos > 0 && best[pos - 1] > d) {
          best[pos] = best[pos - 1];
          --pos;
        }
        best[pos] = d;
      }
    };
    for (int r = 0;; ++r) {
      const int x0 = cx - r, x1 = cx + r, y0 = cy - r, y1 = cy + r;
      for (int gx = std::max(0, x0); gx <= std::min(nx - 1, x1); ++gx) {
        if (y0 >= 0) visit(gx, y0);
        if (r > 0 && y1 < ny) visit(gx, y1);
      }
      for (int gy = std::max(0, y0 + 1); gy <= std::min(ny - 1, y1 - 1); ++gy) {
        if (x0 >= 0) visit(x0, gy);
        if (r > 0 && x1 < nx) visit(x1, gy);
      }
      if (x0 <= 0 && y0 <= 0 && x1 >= nx - 1 && y1 >= ny - 1) break;  // every cell seen
      if (count < k_total) continue;
      // Any point outside the searched block is at least this far away horizontally; the
      // 1e-6 margin covers the float rounding of the squared distances.
      const double reach = std::min(
          std::min(static_cast<double>(qx) - (min_x + x0 * cell), min_x + (x1 + 1) * cell - static_cast<double>(qx)),
          std::min(static_cast<double>(qy) - (min_y + y0 * cell), min_y + (y1 + 1) * cell - static_cast<double>(qy)));
      if (reach > 0.0 && best[k_total - 1] <= reach * reach * (1.0 - 1e-6)) break;
    }
    double dist_sum = 0.0;
    for (int k = 1; k < k_total; ++k) dist_sum += std::sqrt(static_cast<double>(best[k]));
    distances[i] = static_cast<float>(dist_sum / mean_k);
  }
  // PCL's mean and (sample) standard deviation, term by term.
  double sum = 0.0, sq_sum = 0.0;
  for (const float distance : distances) {
    sum += distance;
    sq_sum += distance * distance;
  }
  const double mean = sum / static_cast<double>(n);
  const double variance = (sq_sum - sum * sum / static_cast<double>(n)) / (static_cast<double>(n) - 1);
  const double threshold = mean + stddev_mul * std::sqrt(variance);
  for (int i = 0; i < n; ++i) keep[i] = distances[i] > threshold ? 0 : 1;
  return keep;
}

DepthFusion::DepthFusion(const MappingOptions& options, const StereoRig& rig,
                         const Eigen::Vector3d& up_in_map, std::vector<MapPointSink*> sinks)
    : options_(options), rig_(rig), sinks_(std::move(sinks)) {
  options_.Check();
  rig_.Check();
  ground_from_map_ = GroundFromMap(up_in_map);
  cells_per_tile_ = static_cast<int>(std::round(options_.fusion.tile_size_m /
                                                options_.fusion.voxel_size_m));
}

DepthFusion::Tile* DepthFusion::FindOrCreateTile(const TileKey& key) {
  auto it = tiles_.find(key);
  if (it != tiles_.end()) return it->second.get();
  auto tile = std::make_unique<Tile>();
  tile->heads.assign(static_cast<size_t>(cells_per_tile_) * cells_per_tile_, -1);
  Tile* raw = tile.get();
  tiles_.emplace(key, std::move(tile));
  stats_.max_tiles_in_memory = std::max(stats_.max_tiles_in_memory, tiles_in_memory());
  return raw;
}

void DepthFusion::Integrate(const FusionFrame& frame) {
  if (finished_) throw std::logic_error("DepthFusion::Integrate after Finish");
  const cv::Size size(rig_.width, rig_.height);
  if (frame.depth_m.type() != CV_32FC1 || frame.depth_m.size() != size) {
    throw std::invalid_argument("DepthFusion::Integrate: keyframe " +
                                std::to_string(frame.keyframe_id) +
                                ": expected a CV_32FC1 depth map of the rig's size " +
                                std::to_string(size.width) + "x" + std::to_string(size.height));
  }
  const bool has_normals = !frame.normal_in_cam.empty();
  if (has_normals && (frame.normal_in_cam.type() != CV_32FC3 || frame.normal_in_cam.size() != size)) {
    throw std::invalid_argument("DepthFusion::Integrate: normal map must be CV_32FC3 of the rig's size");
  }
  const bool has_color = !frame.color.empty();
  if (has_color && ((frame.color.type() != CV_8UC3 && frame.color.type() != CV_8UC1) ||
                    frame.color.size() != size)) {
    throw std::invalid_argument("DepthFusion::Integrate: colour must be CV_8UC3 or CV_8UC1 of the rig's size");
  }
  const bool has_depth_sigma = !frame.depth_sigma_m.empty();
  if (has_depth_sigma && (frame.depth_sigma_m.type() != CV_32FC1 || frame.depth_sigma_m.size() != size)) {
    throw std::invalid_argument("DepthFusion::Integrate: depth sigma must be CV_32FC1 of the rig's size");
  }
  const bool has_confidence = !frame.confidence.empty();
  if (has_confidence && (frame.confidence.type() != CV_32FC1 || frame.confidence.size() != size)) {
    throw std::invalid_argument("DepthFusion::Integrate: confidence must be CV_32FC1 of the rig's size");
  }

  Timer timer;
  ++integrate_count_;
  ++stats_.keyframes;
  const FusionOptions& f = options_.fusion;
  // Everything below is in ground-aligned coordinates (x, y horizontal, z = up).
  const Eigen::Matrix3d ground_from_cam = ground_from_map_ * frame.map_from_cam.rotation.toRotationMatrix();
  const Eigen::Vector3d cam_in_ground = ground_from_map_ * frame.map_from_cam.translation;
  const Eigen::Matrix3d map_from_cam_rotation = frame.map_from_cam.rotation.toRotationMatrix();
  const double inv_voxel = 1.0 / f.voxel_size_m;
  const double sigma_scale = f.disparity_sigma_px / (rig_.fx * rig_.baseline_m);
  const double pixel_area_scale = f.pixel_stride * f.pixel_stride / (rig_.fx * rig_.fy);

  TileKey cached_key(std::numeric_limits<int>::min(), 0);
  Tile* cached_tile = nullptr;
  std::set<TileKey> finished_keys_hit;

  for (int v = 0; v < rig_.height; v += f.pixel_stride) {
    const float* depth_row = frame.depth_m.ptr<float>(v);
    for (int u = 0; u < rig_.width; u += f.pixel_stride) {
      const double z = depth_row[u];
      if (!std::isfinite(z) || z <= 0.0) continue;
      if (z < f.min_depth_m || z > f.max_depth_m) {
        ++stats_.pixels_rejected_depth;
        continue;
      }
      const Eigen::Vector3d ray((u - rig_.cx) / rig_.fx, (v - rig_.cy) / rig_.fy, 1.0);
      const Eigen::Vector3d ray_in_ground = ground_from_cam * ray;
      const Eigen::Vector3d p = cam_in_ground + z * ray_in_ground;
      // The depth error moves the point along the ray: its vertical part is what matters
      // for a height map. A floor keeps near-horizontal rays from getting huge weights.
      double sigma_z = sigma_scale * z * z;
      if (has_depth_sigma) {
        const float s = frame.depth_sigma_m.at<float>(v, u);
        if (s > 0.f) sigma_z = s;
      }
      const double sigma_h = std::max(sigma_z * std::abs(ray_in_ground.z()), 0.1 * sigma_z);
      double w = (kWeightSigma / sigma_h) * (kWeightSigma / sigma_h);
      // Ground footprint of the pixel (z^2 / (fx fy) over the cosine of the incidence).
      const double pixel_area = pixel_area_scale * z * z / std::max(std::abs(ray_in_ground.z()), 0.1);
      if (has_confidence) {
        const float c = frame.confidence.at<float>(v, u);
        if (!(c > 0.f)) continue;
        w *= std::min(1.f, c);
      }

      const int ix = static_cast<int>(std::floor(p.x() * inv_voxel));
      const int iy = static_cast<int>(std::floor(p.y() * inv_voxel));
      const TileKey key(FloorDiv(ix, cells_per_tile_), FloorDiv(iy, cells_per_tile_));
      if (key != cached_key) {
        cached_key = key;
        cached_tile = nullptr;
        auto it = tiles_.find(key);
        if (it != tiles_.end()) {
          cached_tile = it->second->state == TileState::kActive ? it->second.get() : nullptr;
        } else if (finished_keys_hit.count(key) == 0 && !finished_tiles_.count(key)) {
          cached_tile = FindOrCreateTile(key);
        }
        if (cached_tile == nullptr) finished_keys_hit.insert(key);
      }
      if (cached_tile == nullptr) {
        ++stats_.pixels_late;
        continue;
      }
      Tile& tile = *cached_tile;
      tile.last_touched = integrate_count_;
      const int lx = ix - key.first * cells_per_tile_;
      const int ly = iy - key.second * cells_per_tile_;
      int& head = tile.heads[static_cast<size_t>(ly) * cells_per_tile_ + lx];

      // The closest agreeing hypothesis of the cell, if any.
      const double h = p.z();
      // The gate and the score (distance / gate) are only computed where they decide
      // something: within min_gate_m every hypothesis passes, and a lone passing one needs
      // no score (the same choice as scoring all, at a fraction of the divisions and roots).
      const auto gate_of = [&](const Hypothesis& hyp) {
        const double sigma_mean_sq = kWeightSigma * kWeightSigma / hyp.sum_w;
        const double sigma = std::sqrt(sigma_h * sigma_h + sigma_mean_sq);
        return std::max(f.min_gate_m, f.gate_sigmas * sigma);
      };
      int best = -1;
      double best_distance = 0.0;
      double best_score = std::numeric_limits<double>::quiet_NaN();  // NaN: not computed yet
      for (int k = head; k >= 0; k = tile.hypotheses[k].next) {
        const Hypothesis& hyp = tile.hypotheses[k];
        const double distance = std::abs(h - hyp.MeanHeight());
        double gate = 0.0;  // 0: not computed
        if (distance > f.min_gate_m) {
          gate = gate_of(hyp);
          if (!(distance <= gate)) continue;
        }
        if (best < 0) {
          best = k;
          best_distance = distance;
          continue;
        }
        if (std::isnan(best_score)) best_score = best_distance / gate_of(tile.hypotheses[best]);
        if (gate == 0.0) gate = gate_of(hyp);
        if (distance / gate < best_score) {
          best_score = distance / gate;
          best = k;
        }
      }
      if (best < 0) {
        Hypothesis fresh;
        fresh.ref_h = static_cast<float>(h);
        fresh.next = head;
        tile.hypotheses.push_back(fresh);
        best = tile.hypotheses.size() - 1;
        head = best;
        ++stats_.hypotheses;
      }
      Hypothesis& hyp = tile.hypotheses[best];
      const double dh = h - hyp.ref_h;
      hyp.sum_w += w;
      const Eigen::Vector3d p_map = frame.map_from_cam * (z * ray);
      hyp.sum_wp[0] += w * p_map.x();
      hyp.sum_wp[1] += w * p_map.y();
      hyp.sum_wp[2] += w * p_map.z();
      hyp.sum_wh += w * dh;
      hyp.sum_wh2 += w * dh * dh;
      hyp.sum_area += static_cast<float>(pixel_area);
      ++hyp.num_observations;
      if (hyp.last_keyframe != frame.keyframe_id) {
        hyp.last_keyframe = frame.keyframe_id;
        ++hyp.views;
      }
      if (has_normals) {
        const cv::Vec3f n = frame.normal_in_cam.at<cv::Vec3f>(v, u);
        const Eigen::Vector3d n_cam(n[0], n[1], n[2]);
        const double norm = n_cam.norm();
        if (std::isfinite(norm) && norm > 0.5) {
          Eigen::Vector3d n_map = map_from_cam_rotation * (n_cam / norm);
          if (n_map.dot(ground_from_map_.row(2).transpose()) < 0.0) n_map = -n_map;
          for (int c = 0; c < 3; ++c) hyp.sum_wn[c] += static_cast<float>(w * n_map[c]);
          hyp.sum_w_normal += static_cast<float>(w);
        }
      }
      if (has_color) {
        float rgb[3];
        if (frame.color.type() == CV_8UC3) {
          const cv::Vec3b bgr = frame.color.at<cv::Vec3b>(v, u);
          rgb[0] = bgr[2];
          rgb[1] = bgr[1];
          rgb[2] = bgr[0];
        } else {
          rgb[0] = rgb[1] = rgb[2] = frame.color.at<std::uint8_t>(v, u);
        }
        for (int c = 0; c < 3; ++c) hyp.sum_wc[c] += static_cast<float>(w) * rgb[c];
        hyp.sum_w_color += static_cast<float>(w);
      }
      ++stats_.pixels_integrated;
    }
  }
  stats_.integrate_ms += timer.ElapsedMs();
  RetireStaleTiles(false);
}

void DepthFusion::ExtractVoxels(Tile* tile) {
  const FusionOptions& f = options_.fusion;
  const double s2 = f.confidence_sigma_m * f.confidence_sigma_m;
  const double voxel_area = f.voxel_size_m * f.voxel_size_m;
  const Eigen::Vector3f up = ground_from_map_.row(2).transpose().cast<float>();
  // At most one voxel per observed cell: one allocation of about the final size (growing by
  // doubling left up to half of it unused while the tile is kept as context).
  size_t observed = 0;
  for (int head : tile->heads) observed += head >= 0 ? 1 : 0;
  tile->voxels.reserve(observed);
  for (int head : tile->heads) {
    if (head < 0) continue;
    // Views, not weights, decide between competing hypotheses: one close-up mismatch (a
    // car, a bird) has a far smaller depth sigma than the road, but only one view.
    int total_views = 0;
    int best = -1;
    for (int k = head; k >= 0; k = tile->hypotheses[k].next) {
      const Hypothesis& candidate = tile->hypotheses[k];
      total_views += candidate.views;
      if (best < 0 || candidate.views > tile->hypotheses[best].views ||
          (candidate.views == tile->hypotheses[best].views &&
           candidate.sum_w > tile->hypotheses[best].sum_w)) {
        best = k;
      }
    }
    const Hypothesis& hyp = tile->hypotheses[best];
    if (hyp.views < f.min_views) {
      ++stats_.dropped_seen_once;
      continue;
    }
    // Cells at the rim of what the views cover get only the pixels whose depth error pushed
    // them outward (too deep = too low): a biased tail. Such cells are only partly covered
    // by each view, which is what this catches.
    const double coverage = hyp.sum_area / (hyp.views * voxel_area);
    if (coverage < f.min_coverage) {
      ++stats_.dropped_partial;
      continue;
    }
    const double support = static_cast<double>(hyp.views) / total_views;
    if (support < f.min_support_ratio) {
      ++stats_.dropped_unsupported;
      continue;
    }
    const double chi2 =
        std::max(0.0, hyp.sum_wh2 - hyp.sum_wh * hyp.sum_wh / hyp.sum_w) / (kWeightSigma * kWeightSigma);
    const double chi2_per_observation = chi2 / hyp.num_observations;
    if (hyp.num_observations > 1 && chi2_per_observation > f.max_chi2_per_observation) {
      ++stats_.dropped_inconsistent;
      continue;
    }
    // Pixels of one keyframe in one cell share their disparity error: count views, not
    // pixels, as independent observations, and inflate by the observed scatter.
    const double effective_w = hyp.sum_w * hyp.views / hyp.num_observations;
    const double sigma_fused_sq = kWeightSigma * kWeightSigma / effective_w *
                                  std::max(1.0, chi2_per_observation);
    FusedVoxel voxel;
    voxel.position_in_map = Eigen::Vector3d(hyp.sum_wp[0], hyp.sum_wp[1], hyp.sum_wp[2]) / hyp.sum_w;
    if (hyp.sum_w_normal > 0.f) {
      const Eigen::Vector3f n(hyp.sum_wn[0], hyp.sum_wn[1], hyp.sum_wn[2]);
      if (n.norm() > 1e-6f * hyp.sum_w_normal) {
        voxel.normal_in_map = n.normalized();
        if (voxel.normal_in_map.dot(up) < 0.f) voxel.normal_in_map = -voxel.normal_in_map;
        voxel.has_normal = true;
      }
    }
    if (hyp.sum_w_color > 0.f) {
      for (int c = 0; c < 3; ++c) {
        const float value = hyp.sum_wc[c] / hyp.sum_w_color;
        voxel.rgb[c] = static_cast<std::uint8_t>(std::clamp(std::lround(value), 0L, 255L));
      }
    }
    voxel.confidence = static_cast<float>(support * s2 / (s2 + sigma_fused_sq));
    voxel.sigma_m = static_cast<float>(std::sqrt(sigma_fused_sq));
    voxel.views = hyp.views;
    tile->voxels.push_back(voxel);
  }
  tile->heads.clear();
  tile->heads.shrink_to_fit();
  tile->hypotheses.clear();
  tile->state = TileState::kRetired;
}

DepthFusion::TileResult DepthFusion::ComputeTile(const TileKey& key, const Tile& own,
                                                const std::vector<const Tile*>& neighbours) const {
  const Timer timer;
  TileResult result;
  result.key = key;
  const Tile* tile = &own;
  const double tile_size = cells_per_tile_ * options_.fusion.voxel_size_m;
  const Eigen::Vector2d tile_min(key.first * tile_size, key.second * tile_size);
  const Eigen::Vector2d tile_max = tile_min + Eigen::Vector2d::Constant(tile_size);
  const double margin = 0.5 * options_.surface.window_size_m + options_.surface.cell_size_m;

  // Own voxels first, then the neighbours' voxels within the margin (context for the
  // outlier filter and the surface windows; emitted by their own tile).
  std::vector<const FusedVoxel*> voxels;
  std::vector<Eigen::Vector3d> points_xyh;
  for (const FusedVoxel& voxel : tile->voxels) {
    voxels.push_back(&voxel);
    points_xyh.push_back(ground_from_map_ * voxel.position_in_map);
  }
  const int num_own = static_cast<int>(voxels.size());
  for (const Tile* neighbour : neighbours) {
    for (const FusedVoxel& voxel : neighbour->voxels) {
      const Eigen::Vector3d xyh = ground_from_map_ * voxel.position_in_map;
      if (xyh.x() < tile_min.x() - margin || xyh.x() > tile_max.x() + margin ||
          xyh.y() < tile_min.y() - margin || xyh.y() > tile_max.y() + margin) {
        continue;
      }
      voxels.push_back(&voxel);
      points_xyh.push_back(xyh);
    }
  }
  const Eigen::Vector3d offset(tile_min.x(), tile_min.y(), 0.0);
  for (Eigen::Vector3d& p : points_xyh) p -= offset;

  // Statistical outlier removal over own + context points (PCL's statistic, on the grid).
  const OutlierFilterOptions& outliers = options_.outliers;
  const std::vector<char> keep = StatisticalOutlierInliers(
      points_xyh, outliers.mean_k, outliers.stddev_mul, options_.fusion.voxel_size_m);
  // Indices into voxels/points_xyh: own kept points first, then the context points within
  // the smoothing radius of the tile (they need heights too), then the rest of the context.
  std::vector<int> order;
  for (int i = 0; i < num_own; ++i) {
    if (keep[i]) {
      order.push_back(i);
    } else {
      ++result.dropped_outlier_filter;
    }
  }
  const int num_own_kept = static_cast<int>(order.size());
  const double near = options_.surface.smoothing_radius_m;
  const Eigen::Vector2d local_max = tile_max - tile_min;
  std::vector<int> far;
  for (int i = num_own; i < static_cast<int>(points_xyh.size()); ++i) {
    if (!keep[i]) continue;
    const Eigen::Vector3d& p = points_xyh[i];
    const bool is_near = p.x() >= -near && p.y() >= -near && p.x() <= local_max.x() + near &&
                         p.y() <= local_max.y() + near;
    if (is_near) {
      order.push_back(i);
    } else {
      far.push_back(i);
    }
  }
  const int num_query = static_cast<int>(order.size());
  order.insert(order.end(), far.begin(), far.end());
  std::vector<Eigen::Vector3d> fit_points;
  fit_points.reserve(order.size());
  for (int index : order) fit_points.push_back(points_xyh[index]);

  std::vector<float> raw_heights;
  std::vector<Eigen::Vector3f> surface_normals;
  HeightsAboveRoad(fit_points, num_query, options_.surface, &raw_heights, &surface_normals);
  std::vector<float> weights(num_query);
  for (int q = 0; q < num_query; ++q) {
    const float sigma = std::max(voxels[order[q]]->sigma_m, 1e-4f);
    weights[q] = 1.f / (sigma * sigma);
  }
  std::vector<float> heights;
  SmoothHeights(fit_points, raw_heights, weights, num_own_kept,
                options_.surface.smoothing_radius_m, options_.surface.step_threshold_m, &heights);

  const Eigen::Matrix3f map_from_ground = ground_from_map_.transpose().cast<float>();
  std::vector<MapPoint>& points = result.points;
  points.reserve(num_own_kept);
  for (int q = 0; q < num_own_kept; ++q) {
    if (!std::isfinite(heights[q])) {
      ++result.dropped_no_surface;
      continue;
    }
    const FusedVoxel& voxel = *voxels[order[q]];
    MapPoint point;
    // The point moves with its smoothed height, along the road's normal.
    point.position_in_map = voxel.position_in_map +
                            (map_from_ground * surface_normals[q]).cast<double>() *
                                static_cast<double>(heights[q] - raw_heights[q]);
    point.normal_in_map = voxel.has_normal ? voxel.normal_in_map : map_from_ground * surface_normals[q];
    point.red = voxel.rgb[0];
    point.green = voxel.rgb[1];
    point.blue = voxel.rgb[2];
    point.height_m = heights[q];
    point.confidence = voxel.confidence;
    point.observations = voxel.views;
    points.push_back(point);
  }
  result.compute_ms = timer.ElapsedMs();
  return result;
}

void DepthFusion::EmitPendingTiles() {
  if (pending_.empty()) return;
  if (worker_.joinable()) worker_.join();
  if (worker_error_) {
    std::exception_ptr error = worker_error_;
    worker_error_ = nullptr;
    pending_.clear();
    std::rethrow_exception(error);
  }
  // In key order, exactly as a sequential run would emit them.
  MapTile tile;
  tile.size_m = cells_per_tile_ * options_.fusion.voxel_size_m;
  tile.ground_from_map = ground_from_map_;
  for (TileResult& result : pending_) {
    stats_.dropped_outlier_filter += result.dropped_outlier_filter;
    stats_.dropped_no_surface += result.dropped_no_surface;
    stats_.points_emitted += static_cast<long>(result.points.size());
    stats_.finish_tiles_ms += result.compute_ms;
    ++stats_.tiles_finished;
    tile.x = result.key.first;
    tile.y = result.key.second;
    for (MapPointSink* sink : sinks_) sink->ConsumeTile(tile, result.points);
    tiles_.at(result.key)->state = TileState::kProcessed;
  }
  pending_.clear();
}

void DepthFusion::RetireStaleTiles(bool all) {
  Timer timer;
  // The tiles launched by the previous call are done by now (they ran beside this keyframe's
  // integration); emitting them first keeps the sequence of states, and so the output,
  // independent of timing and thread count.
  EmitPendingTiles();
  auto neighbours_all = [this](const TileKey& key, auto predicate) {
    for (int dy = -1; dy <= 1; ++dy) {
      for (int dx = -1; dx <= 1; ++dx) {
        if (dx == 0 && dy == 0) continue;
        auto it = tiles_.find(TileKey(key.first + dx, key.second + dy));
        if (it != tiles_.end() && !predicate(*it->second)) return false;
      }
    }
    return true;
  };
  // A processed tile is kept as context until all its neighbours are processed too.
  for (auto it = tiles_.begin(); it != tiles_.end();) {
    if (it->second->state == TileState::kProcessed &&
        neighbours_all(it->first, [](const Tile& t) { return t.state == TileState::kProcessed; })) {
      finished_tiles_.insert(it->first);
      it = tiles_.erase(it);
    } else {
      ++it;
    }
  }
  for (auto& [key, tile] : tiles_) {
    if (tile->state != TileState::kActive) continue;
    if (all || integrate_count_ - tile->last_touched >= options_.fusion.tile_retire_keyframes) {
      ExtractVoxels(tile.get());
    }
  }
  // Retired tiles with no active neighbour are final: filter, fit and emit them. Their own
  // and their neighbours' voxels no longer change and no tile is erased before they are
  // emitted, so the work can run on a worker thread while the next keyframe is integrated.
  struct Job {
    TileKey key;
    const Tile* tile;
    std::vector<const Tile*> neighbours;
  };
  std::vector<Job> jobs;
  for (auto& [key, tile] : tiles_) {
    if (tile->state != TileState::kRetired) continue;
    if (!neighbours_all(key, [](const Tile& t) { return t.state != TileState::kActive; })) continue;
    Job job{key, tile.get(), {}};
    for (int dy = -1; dy <= 1; ++dy) {
      for (int dx = -1; dx <= 1; ++dx) {
        if (dx == 0 && dy == 0) continue;
        auto it = tiles_.find(TileKey(key.first + dx, key.second + dy));
        if (it != tiles_.end() && it->second->state != TileState::kActive) {
          job.neighbours.push_back(it->second.get());
        }
      }
    }
    tile->state = TileState::kProcessing;
    jobs.push_back(std::move(job));
  }
  stats_.finish_tiles_ms += timer.ElapsedMs();
  if (jobs.empty()) return;
  if (all) {
    // The last tiles, all final at once: one batch of one tile per thread at a time, each
    // emitted before the next is computed, so that the points of only a few tiles are held
    // (not those of every remaining tile). The tiles reach the sinks in the same order, with
    // the same inputs (emitting erases nothing).
    const size_t batch = static_cast<size_t>(std::max(1, cv::getNumThreads()));
    for (size_t first = 0; first < jobs.size(); first += batch) {
      pending_.resize(std::min(batch, jobs.size() - first));
      try {
        cv::parallel_for_(cv::Range(0, static_cast<int>(pending_.size())), [&](const cv::Range& range) {
          for (int i = range.start; i < range.end; ++i) {
            const Job& job = jobs[first + i];
            pending_[i] = ComputeTile(job.key, *job.tile, job.neighbours);
          }
        });
      } catch (...) {
        worker_error_ = std::current_exception();
      }
      EmitPendingTiles();
    }
    return;
  }
  pending_.resize(jobs.size());
  auto work = [this, jobs = std::move(jobs)] {
    try {
      cv::parallel_for_(cv::Range(0, static_cast<int>(jobs.size())), [&](const cv::Range& range) {
        for (int i = range.start; i < range.end; ++i) {
          pending_[i] = ComputeTile(jobs[i].key, *jobs[i].tile, jobs[i].neighbours);
        }
      });
    } catch (...) {
      worker_error_ = std::current_exception();
    }
  };
  if (cv::getNumThreads() <= 1) {
    work();
  } else {
    worker_ = std::thread([work = std::move(work)] {
      pthread_setname_np(pthread_self(), "map-tiles");  // for profilers and top -H
      work();
    });
  }
}

void DepthFusion::Finish() {
  if (finished_) return;
  finished_ = true;
  RetireStaleTiles(true);
  // Every tile is processed now; release them.
  for (auto& [key, tile] : tiles_) finished_tiles_.insert(key);
  tiles_.clear();
}

DepthFusion::~DepthFusion() {
  if (worker_.joinable()) worker_.join();
}

}  // namespace pavemap
