#include "mapping/surface_fit.h"

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <limits>
#include <unordered_map>

namespace pavemap {
namespace {

int NumCoefficients(int order) { return order == 1 ? 3 : 6; }

Eigen::Matrix<double, 6, 1> Basis(const Eigen::Vector2d& d) {
  Eigen::Matrix<double, 6, 1> basis;
  basis << 1.0, d.x(), d.y(), d.x() * d.x(), d.x() * d.y(), d.y() * d.y();
  return basis;
}

double Median(std::vector<double>* values) {
  if (values->empty()) return 0.0;
  const size_t mid = values->size() / 2;
  std::nth_element(values->begin(), values->begin() + mid, values->end());
  return (*values)[mid];
}

double TukeyWeight(double residual, double c) {
  const double u = residual / c;
  if (std::abs(u) >= 1.0) return 0.0;
  const double s = 1.0 - u * u;
  return s * s;
}

}  // namespace

double LocalSurface::Evaluate(const Eigen::Vector2d& xy) const {
  return coefficients.dot(Basis(xy - centre));
}

Eigen::Vector2d LocalSurface::Gradient(const Eigen::Vector2d& xy) const {
  const Eigen::Vector2d d = xy - centre;
  const auto& c = coefficients;
  return Eigen::Vector2d(c[1] + 2.0 * c[3] * d.x() + c[4] * d.y(),
                         c[2] + c[4] * d.x() + 2.0 * c[5] * d.y());
}

LocalSurface FitLocalSurface(const std::vector<Eigen::Vector3d>& points_xyh,
                             const Eigen::Vector2d& centre, const SurfaceFitOptions& options) {
  LocalSurface surface;
  surface.centre = centre;
  const int n = static_cast<int>(points_xyh.size());
  const int m = NumCoefficients(options.order);
  if (n < options.min_points) return surface;

  std::vector<double> scratch(n);
  for (int i = 0; i < n; ++i) scratch[i] = points_xyh[i].z();
  surface.coefficients[0] = Median(&scratch);

  std::vector<double> residuals(n);
  double c = options.initial_tukey_c_m;
  for (int iteration = 0; iteration < options.iterations; ++iteration) {
    Eigen::Matrix<double, 6, 6> normal = Eigen::Matrix<double, 6, 6>::Zero();
    Eigen::Matrix<double, 6, 1> rhs = Eigen::Matrix<double, 6, 1>::Zero();
    int num_inliers = 0;
    for (int i = 0; i < n; ++i) {
      const Eigen::Matrix<double, 6, 1> basis = Basis(points_xyh[i].head<2>() - centre);
      residuals[i] = points_xyh[i].z() - surface.coefficients.dot(basis);
      const double w = TukeyWeight(residuals[i], c);
      if (w <= 0.0) continue;
      ++num_inliers;
      normal.topLeftCorner(m, m).noalias() += w * basis.head(m) * basis.head(m).transpose();
      rhs.head(m) += w * points_xyh[i].z() * basis.head(m);
    }
    if (num_inliers < options.min_points) return surface;
    // A small ridge keeps a window whose points lie on a line (a narrow strip) solvable: the
    // slope across the strip then stays near zero instead of blowing up.
    for (int k = 1; k < m; ++k) normal(k, k) += 1e-6 * normal(0, 0);
    Eigen::Matrix<double, 6, 1> solution = Eigen::Matrix<double, 6, 1>::Zero();
    solution.head(m) = normal.topLeftCorner(m, m).ldlt().solve(rhs.head(m));
    if (!solution.allFinite()) return surface;
    surface.coefficients = solution;

    // The scale from the points that are still inliers, so that damage and the far side of a
    // kerb (zero weight) do not inflate it.
    scratch.clear();
    for (int i = 0; i < n; ++i) {
      const Eigen::Matrix<double, 6, 1> basis = Basis(points_xyh[i].head<2>() - centre);
      residuals[i] = points_xyh[i].z() - surface.coefficients.dot(basis);
      if (std::abs(residuals[i]) < c) scratch.push_back(std::abs(residuals[i]));
    }
    const double sigma = 1.4826 * Median(&scratch);
    surface.robust_sigma_m = sigma;
    surface.num_inliers = static_cast<int>(scratch.size());
    // The first two iterations keep the wide initial scale: the median start is only a level.
    if (iteration >= 1) c = std::max(options.tukey_c * sigma, options.min_tukey_c_m);
  }
  surface.valid = surface.num_inliers >= options.min_points;
  return surface;
}

void HeightsAboveRoad(const std::vector<Eigen::Vector3d>& points_xyh, int num_query,
                      const SurfaceFitOptions& options, std::vector<float>* heights_m,
                      std::vector<Eigen::Vector3f>* normals_xyh) {
  const float nan = std::numeric_limits<float>::quiet_NaN();
  heights_m->assign(num_query, nan);
  normals_xyh->assign(num_query, Eigen::Vector3f(0.f, 0.f, 1.f));
  if (num_query <= 0) return;

  // The grid of surface cells covers the query points; the bucket grid of all points (same
  // pitch) answers the window queries.
  Eigen::Vector2d query_min = points_xyh[0].head<2>(), query_max = query_min;
  for (int i = 0; i < num_query; ++i) {
    query_min = query_min.cwiseMin(points_xyh[i].head<2>());
    query_max = query_max.cwiseMax(points_xyh[i].head<2>());
  }
  const double pitch = options.cell_size_m;
  const double half_window = 0.5 * options.window_size_m;
  const Eigen::Vector2d origin = query_min - Eigen::Vector2d::Constant(half_window + pitch);
  const Eigen::Vector2d extent = query_max + Eigen::Vector2d::Constant(half_window + pitch) - origin;
  const int nx = static_cast<int>(std::ceil(extent.x() / pitch)) + 1;
  const int ny = static_cast<int>(std::ceil(extent.y() / pitch)) + 1;

  std::vector<std::vector<int>> buckets(static_cast<size_t>(nx) * ny);
  for (int i = 0; i < static_cast<int>(points_xyh.size()); ++i) {
    const Eigen::Vector2d g = (points_xyh[i].head<2>() - origin) / pitch;
    const int bx = static_cast<int>(std::floor(g.x()));
    const int by = static_cast<int>(std::floor(g.y()));
    if (bx < 0 || by < 0 || bx >= nx || by >= ny) continue;  // beyond any window
    buckets[static_cast<size_t>(by) * nx + bx].push_back(i);
  }

  // Surfaces at the cell centres, fitted only where a query point may need them.
  std::vector<char> needed(static_cast<size_t>(nx) * ny, 0);
  for (int i = 0; i < num_query; ++i) {
    const Eigen::Vector2d g = (points_xyh[i].head<2>() - origin) / pitch - Eigen::Vector2d(0.5, 0.5);
    const int gx = static_cast<int>(std::floor(g.x()));
    const int gy = static_cast<int>(std::floor(g.y()));
    for (int dy = 0; dy <= 1; ++dy) {
      for (int dx = 0; dx <= 1; ++dx) {
        const int cx = gx + dx, cy = gy + dy;
        if (cx >= 0 && cy >= 0 && cx < nx && cy < ny) needed[static_cast<size_t>(cy) * nx + cx] = 1;
      }
    }
  }
  std::vector<LocalSurface> surfaces(static_cast<size_t>(nx) * ny);
  const int reach = static_cast<int>(std::ceil(half_window / pitch));
  std::vector<int> window;
  std::vector<Eigen::Vector3d> fit_points;
  for (int cy = 0; cy < ny; ++cy) {
    for (int cx = 0; cx < nx; ++cx) {
      if (!needed[static_cast<size_t>(cy) * nx + cx]) continue;
      const Eigen::Vector2d centre = origin + pitch * Eigen::Vector2d(cx + 0.5, cy + 0.5);
      window.clear();
      for (int by = std::max(0, cy - reach); by <= std::min(ny - 1, cy + reach); ++by) {
        for (int bx = std::max(0, cx - reach); bx <= std::min(nx - 1, cx + reach); ++bx) {
          for (int index : buckets[static_cast<size_t>(by) * nx + bx]) {
            const Eigen::Vector2d d = points_xyh[index].head<2>() - centre;
            if (std::abs(d.x()) <= half_window && std::abs(d.y()) <= half_window) {
              window.push_back(index);
            }
          }
        }
      }
      const size_t stride =
          std::max<size_t>(1, (window.size() + options.max_fit_points - 1) / options.max_fit_points);
      fit_points.clear();
      for (size_t k = 0; k < window.size(); k += stride) fit_points.push_back(points_xyh[window[k]]);
      surfaces[static_cast<size_t>(cy) * nx + cx] = FitLocalSurface(fit_points, centre, options);
    }
  }

  for (int i = 0; i < num_query; ++i) {
    const Eigen::Vector2d xy = points_xyh[i].head<2>();
    const Eigen::Vector2d g = (xy - origin) / pitch - Eigen::Vector2d(0.5, 0.5);
    const int gx = static_cast<int>(std::floor(g.x()));
    const int gy = static_cast<int>(std::floor(g.y()));
    const double tx = g.x() - gx, ty = g.y() - gy;
    double value[4], weight[4];
    Eigen::Vector2d gradient[4];
    int count = 0;
    double lowest = std::numeric_limits<double>::infinity();
    double highest = -lowest;
    for (int dy = 0; dy <= 1; ++dy) {
      for (int dx = 0; dx <= 1; ++dx) {
        const int cx = gx + dx, cy = gy + dy;
        if (cx < 0 || cy < 0 || cx >= nx || cy >= ny) continue;
        const LocalSurface& surface = surfaces[static_cast<size_t>(cy) * nx + cx];
        if (!surface.valid) continue;
        value[count] = surface.Evaluate(xy);
        gradient[count] = surface.Gradient(xy);
        weight[count] = (dx ? tx : 1.0 - tx) * (dy ? ty : 1.0 - ty);
        lowest = std::min(lowest, value[count]);
        highest = std::max(highest, value[count]);
        ++count;
      }
    }
    if (count == 0) continue;
    double surface_h = 0.0;
    Eigen::Vector2d surface_gradient = Eigen::Vector2d::Zero();
    if (highest - lowest > options.step_threshold_m) {
      // A step between the windows (kerb): blending would put both sides off the road.
      int best = 0;
      for (int k = 1; k < count; ++k) {
        if (std::abs(points_xyh[i].z() - value[k]) < std::abs(points_xyh[i].z() - value[best])) {
          best = k;
        }
      }
      surface_h = value[best];
      surface_gradient = gradient[best];
    } else {
      double weight_sum = 0.0;
      for (int k = 0; k < count; ++k) weight_sum += weight[k];
      for (int k = 0; k < count; ++k) {
        const double w = weight_sum > 1e-12 ? weight[k] / weight_sum : 1.0 / count;
        surface_h += w * value[k];
        surface_gradient += w * gradient[k];
      }
    }
    const Eigen::Vector3d normal =
        Eigen::Vector3d(-surface_gradient.x(), -surface_gradient.y(), 1.0).normalized();
    (*heights_m)[i] = static_cast<float>((points_xyh[i].z() - surface_h) * normal.z());
    (*normals_xyh)[i] = normal.cast<float>();
  }
}

void SmoothHeights(const std::vector<Eigen::Vector3d>& points_xyh,
                   const std::vector<float>& heights_m, const std::vector<float>& weights,
                   int num_out, double radius_m, double step_m, std::vector<float>* smoothed_m) {
  smoothed_m->assign(heights_m.begin(), heights_m.begin() + num_out);
  if (radius_m <= 0.0 || num_out == 0) return;
  const int n = static_cast<int>(heights_m.size());
  // Buckets of edge radius_m: the neighbours of a point are in its 3x3 block.
  std::unordered_map<long long, std::vector<int>> buckets;
  auto key = [](long long bx, long long by) { return (by << 32) ^ (bx & 0xffffffffLL); };
  for (int i = 0; i < n; ++i) {
    if (!std::isfinite(heights_m[i])) continue;
    const long long bx = static_cast<long long>(std::floor(points_xyh[i].x() / radius_m));
    const long long by = static_cast<long long>(std::floor(points_xyh[i].y() / radius_m));
    buckets[key(bx, by)].push_back(i);
  }
  const double r2 = radius_m * radius_m;
  std::vector<int> neighbours;
  for (int i = 0; i < num_out; ++i) {
    if (!std::isfinite(heights_m[i])) continue;
    const long long bx = static_cast<long long>(std::floor(points_xyh[i].x() / radius_m));
    const long long by = static_cast<long long>(std::floor(points_xyh[i].y() / radius_m));
    neighbours.clear();
    for (long long dy = -1; dy <= 1; ++dy) {
      for (long long dx = -1; dx <= 1; ++dx) {
        auto it = buckets.find(key(bx + dx, by + dy));
        if (it == buckets.end()) continue;
        for (int j : it->second) {
          if ((points_xyh[j].head<2>() - points_xyh[i].head<2>()).squaredNorm() <= r2) {
            neighbours.push_back(j);
          }
        }
      }
    }
    double mean = heights_m[i];
    for (int pass = 0; pass < 2; ++pass) {
      double sum = 0.0, sum_w = 0.0;
      for (int j : neighbours) {
        if (pass == 1 && std::abs(heights_m[j] - mean) > step_m) continue;
        sum += weights[j] * heights_m[j];
        sum_w += weights[j];
      }
      if (sum_w > 0.0) mean = sum / sum_w;
    }
    (*smoothed_m)[i] = static_cast<float>(mean);
  }
}

}  // namespace pavemap
