#pragma once

// Height above the road: a robust low-order surface fitted over a sliding window of the fused
// cloud. Pure Eigen, no PCL, so it is tested on its own.

#include <Eigen/Core>
#include <vector>

#include "mapping/mapping_options.h"

namespace pavemap {

// A surface h = f(x, y) about a centre: c0 + c1 dx + c2 dy [+ c3 dx^2 + c4 dx dy + c5 dy^2].
struct LocalSurface {
  Eigen::Vector2d centre = Eigen::Vector2d::Zero();
  Eigen::Matrix<double, 6, 1> coefficients = Eigen::Matrix<double, 6, 1>::Zero();
  bool valid = false;
  double robust_sigma_m = 0.0;  // of the inlier residuals
  int num_inliers = 0;

  double Evaluate(const Eigen::Vector2d& xy) const;
  // (df/dx, df/dy) at xy.
  Eigen::Vector2d Gradient(const Eigen::Vector2d& xy) const;
};

// Fits a surface of options.order to points (x, y, h) (already selected for one window) with
// iteratively reweighted least squares and Tukey's biweight, started from the median height
// so that a minority of depressed points (a pothole) or a step (a kerb) does not pull it.
LocalSurface FitLocalSurface(const std::vector<Eigen::Vector3d>& points_xyh,
                             const Eigen::Vector2d& centre, const SurfaceFitOptions& options);

// For the first num_query points of points_xyh (ground-aligned coordinates: x, y horizontal,
// h up), the signed distance to the road surface fitted on a grid of windows over all points
// (the others are context, e.g. a margin from neighbouring tiles) and the surface's unit
// normal (x, y, h). Points without a surface nearby get NaN heights.
void HeightsAboveRoad(const std::vector<Eigen::Vector3d>& points_xyh, int num_query,
                      const SurfaceFitOptions& options, std::vector<float>* heights_m,
                      std::vector<Eigen::Vector3f>* normals_xyh);

// Denoises heights: for each of the first num_out points, the inverse-variance weighted mean
// of the heights of the points within `radius_m` (horizontally; all points with a finite
// height take part), in two passes so that neighbours more than step_m from the first mean
// (the other side of a kerb) are left out. weights: 1 / sigma^2 per point.
void SmoothHeights(const std::vector<Eigen::Vector3d>& points_xyh,
                   const std::vector<float>& heights_m, const std::vector<float>& weights,
                   int num_out, double radius_m, double step_m, std::vector<float>* smoothed_m);

}  // namespace pavemap
