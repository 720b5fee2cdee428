#pragma once

// Fuses keyframe depth (and normal, colour) maps with their poses into the dense pavement
// map, tile by tile along the flight, and hands finished tiles (filtered, with heights above
// the road) to sinks. Memory holds only the tiles near the latest keyframes.
//
//   DepthFusion fusion(options, rig, up_in_map, {&ply_writer, &damage_detector});
//   for (each keyframe) fusion.Integrate(frame);   // frame.map_from_cam, frame.depth_m, ...
//   fusion.Finish();

#include <Eigen/Core>
#include <map>
#include <memory>
#include <opencv2/core/mat.hpp>
#include <exception>
#include <set>
#include <thread>
#include <utility>
#include <vector>

#include "core/rigid3d.h"
#include "core/stereo_rig.h"
#include "mapping/map_point.h"
#include "mapping/mapping_options.h"

namespace pavemap {

// One keyframe's dense measurements, all images of the rectified left camera.
struct FusionFrame {
  int keyframe_id = 0;
  // The left camera's pose in the map frame (enu_from_world * world_from_cam when
  // georeferenced).
  Rigid3d map_from_cam;
  // CV_32FC1 depth (z in the camera frame, metres); <= 0 or non-finite = no measurement
  // (stereo's DepthFromDisparity / StereoMatcher::Compute give it).
  cv::Mat depth_m;
  // Optional CV_32FC1 per-pixel depth sigma (metres), e.g. of motion-stereo depth with its own
  // baseline; where empty or <= 0 the rig's z^2 / (fx b) * disparity_sigma_px is used.
  cv::Mat depth_sigma_m;
  // Optional CV_32FC3 unit normals in the camera frame; a zero or non-finite one is skipped.
  cv::Mat normal_in_cam;
  // Optional CV_8UC3 (BGR, OpenCV's order) or CV_8UC1 image.
  cv::Mat color;
  // Optional CV_32FC1 per-pixel confidence in [0, 1] (e.g. from the stereo matcher); it
  // multiplies the pixel's weight.
  cv::Mat confidence;
};

struct FusionStats {
  long keyframes = 0;
  long pixels_integrated = 0;
  long pixels_rejected_depth = 0;      // outside the depth range
  long pixels_late = 0;                // fell into a tile already finished (a revisit)
  long hypotheses = 0;                 // surface hypotheses created
  long dropped_seen_once = 0;          // fewer than min_views keyframes
  long dropped_unsupported = 0;        // cell's views disagree (support ratio)
  long dropped_partial = 0;            // cell only partly covered by its views (rim)
  long dropped_inconsistent = 0;       // chi^2 test
  long dropped_outlier_filter = 0;     // PCL statistical outlier removal
  long dropped_no_surface = 0;         // no road surface could be fitted nearby
  long points_emitted = 0;
  int tiles_finished = 0;
  int max_tiles_in_memory = 0;
  double integrate_ms = 0.0;           // total time in Integrate (without tile finishing)
  double finish_tiles_ms = 0.0;        // total time filtering/fitting/emitting tiles
};

// The ground-aligned basis about `up_in_map` (rows: x, y horizontal, z = up; x is the map's
// x axis made horizontal, so in ENU it is the identity). Throws std::invalid_argument for a
// zero or non-finite vector.
Eigen::Matrix3d GroundFromMap(const Eigen::Vector3d& up_in_map);

// Statistical outlier removal of a nearly 2.5-D cloud: the same statistic, decision and float
// arithmetic as pcl::StatisticalOutlierRemoval<pcl::PointXYZ> (mean distance of each point to
// its mean_k exact nearest neighbours in 3-D; a point is an outlier when that exceeds the
// mean over all points + stddev_mul standard deviations), but the neighbours come from a
// horizontal grid of `grid_cell_m` cells searched ring by ring instead of a k-d tree: the
// fused voxels hold at most one point per map cell, so ~25 grid cells answer each query
// (PCL's k-d tree took a fifth of the map stage's CPU). Points are cast to float as PCL's
// cloud would hold them. Returns 1 (keep) / 0 per point; all 1 when there are no more than
// mean_k + 1 points or mean_k <= 0.
std::vector<char> StatisticalOutlierInliers(const std::vector<Eigen::Vector3d>& points,
                                            int mean_k, double stddev_mul, double grid_cell_m);

class DepthFusion {
 public:
  // up_in_map: the road's up direction in the map frame ((0, 0, 1) in ENU); heights and the
  // horizontal tiling are taken about it. Sinks must outlive the fusion.
  DepthFusion(const MappingOptions& options, const StereoRig& rig,
              const Eigen::Vector3d& up_in_map, std::vector<MapPointSink*> sinks);
  ~DepthFusion();
  DepthFusion(const DepthFusion&) = delete;
  DepthFusion& operator=(const DepthFusion&) = delete;

  // Adds one keyframe, then finishes the tiles that are out of reach (with more than one
  // OpenCV thread on a worker thread, overlapping the next keyframe; the points reach the
  // sinks in the same order either way, one Integrate later). Throws
  // std::invalid_argument when the images' sizes or types do not match the rig.
  void Integrate(const FusionFrame& frame);
  // Finishes every remaining tile. Integrate must not be called afterwards.
  void Finish();

  const FusionStats& stats() const { return stats_; }
  int tiles_in_memory() const { return static_cast<int>(tiles_.size()); }

  // The ground-aligned basis: x = east-like, y = north-like, z = up (rows), so that
  // ground_from_map * p gives (x, y, h).
  const Eigen::Matrix3d& ground_from_map() const { return ground_from_map_; }

 private:
  struct Hypothesis;
  struct Tile;
  using TileKey = std::pair<int, int>;

  // A finished tile's points and counts, computed without touching shared state.
  struct TileResult {
    TileKey key;
    std::vector<MapPoint> points;
    long dropped_outlier_filter = 0;
    long dropped_no_surface = 0;
    double compute_ms = 0.0;
  };

  Tile* FindOrCreateTile(const TileKey& key);
  void RetireStaleTiles(bool all);
  void ExtractVoxels(Tile* tile);
  // Outlier filter, surface fit and heights of one retired tile, with its retired or
  // processed neighbours as context.
  TileResult ComputeTile(const TileKey& key, const Tile& tile,
                         const std::vector<const Tile*>& neighbours) const;
  // Waits for the tiles launched by the last RetireStaleTiles and hands them to the sinks.
  void EmitPendingTiles();

  MappingOptions options_;
  StereoRig rig_;
  Eigen::Matrix3d ground_from_map_;
  std::vector<MapPointSink*> sinks_;
  std::map<TileKey, std::unique_ptr<Tile>> tiles_;
  // Tiles already written out and released: later observations of them are dropped.
  std::set<TileKey> finished_tiles_;
  int cells_per_tile_ = 0;
  long integrate_count_ = 0;
  bool finished_ = false;
  FusionStats stats_;
  // Tiles being finished on worker_ (in key order), emitted by the next RetireStaleTiles.
  std::vector<TileResult> pending_;
  std::thread worker_;
  std::exception_ptr worker_error_;
};

}  // namespace pavemap
