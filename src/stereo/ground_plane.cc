#include "stereo/ground_plane.h"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <limits>
#include <opencv2/imgproc.hpp>
#include <random>
#include <sstream>

#include "stereo/spline_rows.h"

namespace pavemap {
namespace {

// Fewer samples than this cannot tell a plane from noise.
constexpr int kMinSamples = 50;

std::string Format(const char* what, double value, const char* bound_name, double bound) {
  std::ostringstream text;
  text.precision(3);
  text << what << " " << value << " " << bound_name << " " << bound;
  return text.str();
}

// Least squares disparity = a*u + b*v + c over the selected samples, by the normal equations
// on coordinates centred on their mean (centring keeps them well conditioned: the raw u^2
// terms would not be; and the centred columns are orthogonal to the constant one, so c is the
// mean disparity and (a, b) solve a 2x2 system).
bool SolveDisparityPlane(const std::vector<DisparitySample>& samples,
                         const std::vector<int>& selected, Eigen::Vector3d* coefficients) {
  if (selected.size() < 3) return false;
  double mean_u = 0.0, mean_v = 0.0;
  for (int i : selected) {
    mean_u += samples[i].u;
    mean_v += samples[i].v;
  }
  mean_u /= selected.size();
  mean_v /= selected.size();
  double suu = 0.0, suv = 0.0, svv = 0.0, sud = 0.0, svd = 0.0, sd = 0.0;
  for (int i : selected) {
    const DisparitySample& s = samples[i];
    const double u = s.u - mean_u, v = s.v - mean_v, d = s.disparity;
    suu += u * u;
    suv += u * v;
    svv += v * v;
    sud += u * d;
    svd += v * d;
    sd += d;
  }
  const double det = suu * svv - suv * suv;
  if (!(suu > 0.0) || !(svv > 0.0) || !(det > 1e-12 * suu * svv)) return false;
  const double a = (svv * sud - suv * svd) / det;
  const double b = (suu * svd - suv * sud) / det;
  const double c = sd / static_cast<double>(selected.size());
  *coefficients = Eigen::Vector3d(a, b, c - a * mean_u - b * mean_v);
  return coefficients->allFinite();
}

// RANSAC draws needed to have drawn an all-inlier sample of three with probability
// `confidence` when the inlier ratio is count / total (confidence 1: max_iterations).
int RequiredRansacIterations(int count, int total, double confidence, int max_iterations) {
  if (!(confidence < 1.0) || total <= 0) return max_iterations;
  const double w = static_cast<double>(count) / total;
  const double all_inliers = w * w * w;
  if (!(all_inliers > 1e-12)) return max_iterations;
  if (all_inliers >= 1.0) return 1;
  const double needed = std::ceil(std::log(1.0 - confidence) / std::log(1.0 - all_inliers));
  return static_cast<int>(std::min<double>(max_iterations, std::max(1.0, needed)));
}

// Plane through three points as (unit normal, offset) with n . X + offset = 0.
bool PlaneThroughPoints(const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                        const Eigen::Vector3d& c, Eigen::Vector3d* normal, double* offset) {
  const Eigen::Vector3d cross = (b - a).cross(c - a);
  const double norm = cross.norm();
  if (!(norm > 1e-12)) return false;
  *normal = cross / norm;
  *offset = -normal->dot(a);
  return true;
}

// Orients n . X + d = 0 so that n points toward the origin (the camera): d > 0.
void OrientTowardCamera(Eigen::Vector3d* normal, double* offset) {
  if (*offset < 0.0) {
    *normal = -*normal;
    *offset = -*offset;
  }
}

void ComputeMetricResiduals(const std::vector<DisparitySample>& samples,
                            const std::vector<int>& inliers, const StereoRig& rig,
                            GroundPlane* plane) {
  double sum_m = 0.0, sum_px = 0.0;
  const Eigen::Vector3d& k = plane->disparity_coefficients;
  for (int i : inliers) {
    const DisparitySample& s = samples[i];
    const Eigen::Vector3d point = rig.Backproject(s.u, s.v, s.disparity);
    const double distance = plane->SignedDistance(point);
    const double residual_px = s.disparity - (k(0) * s.u + k(1) * s.v + k(2));
    sum_m += distance * distance;
    sum_px += residual_px * residual_px;
  }
  const double n = std::max<size_t>(1, inliers.size());
  plane->rms_m = std::sqrt(sum_m / n);
  plane->rms_px = std::sqrt(sum_px / n);
}

// Gauss–Newton alignment of the left pixels with the right image warped through the
// plane-induced disparity a*u + b*v + c, with a gain and bias between the two images, Huber on
// the intensity residual. The state is (a, b, c, gain, bias) and the robust scale. The right
// image is sampled by a quintic spline along its rows, whose value and exact derivative give the
// residual and its Jacobian: bilinear sampling biased the plane's tilt (stereo/spline_rows.h).
class PhotometricPlaneFit {
 public:
  struct Pixel {
    float u, v, intensity;
    int cell;  // index of the pixel's cell for the off-plane test
  };

  PhotometricPlaneFit(const QuinticSplineRows& right, std::vector<Pixel> pixels,
                      const Eigen::Vector3d& coefficients)
      : right_(right), pixels_(std::move(pixels)),
        active_(pixels_.size(), 1), coefficients_(coefficients) {}

  const Eigen::Vector3d& coefficients() const { return coefficients_; }
  const std::vector<Pixel>& pixels() const { return pixels_; }
  void Deactivate(size_t pixel) { active_[pixel] = 0; }

  // Up to `iterations` steps over the active pixels; false when too few of them fall inside
  // the right image or the step is not finite. first_cost / last_cost: the mean robust cost
  // at the first and last linearisation point of this call.
  bool Solve(int iterations, const StereoRig& rig, double* first_cost, double* last_cost) {
    *first_cost = -1.0;
    for (int iteration = 0; iteration < iterations; ++iteration) {
      Warp();
      if (warped_.size() < 100) return false;
      if (scale_ < 0.0) scale_ = RobustScale();
      Eigen::Matrix<double, 5, 1> step;
      const double cost = NormalEquationsStep(&step);
      if (*first_cost < 0.0) *first_cost = cost;
      *last_cost = cost;
      if (!step.allFinite()) return false;
      coefficients_ += step.head<3>();
      gain_ += step(3);
      bias_ += step(4);
      if (std::abs(step(2)) + std::abs(step(0)) * rig.width + std::abs(step(1)) * rig.height <
          1e-4) {
        break;
      }
    }
    return true;
  }

  // A cell's own alignment against the current plane: the disparity offset that would align
  // its active pixels (one Gauss–Newton step in c alone) and that offset's information
  // Σ w s² / scale² (1 / variance), at the cell's mean pixel.
  struct CellOffset {
    double u = 0.0, v = 0.0;
    double offset_px = 0.0;
    double information = 0.0;  // 0: no textured pixel in the cell
  };
  std::vector<CellOffset> CellOffsets(int num_cells) {
    Warp();
    std::vector<double> sum_ss(num_cells, 0.0), sum_sr(num_cells, 0.0);
    std::vector<double> sum_u(num_cells, 0.0), sum_v(num_cells, 0.0);
    std::vector<int> count(num_cells, 0);
    const double huber = 1.345 * scale_;
    for (const Sample& w : warped_) {
      const Pixel& p = pixels_[w.pixel];
      const double r = gain_ * w.value + bias_ - p.intensity;
      const double weight = std::abs(r) <= huber ? 1.0 : huber / std::abs(r);
      const double slope = -gain_ * w.slope;
      sum_ss[p.cell] += weight * slope * slope;
      sum_sr[p.cell] += weight * slope * r;
      sum_u[p.cell] += p.u;
      sum_v[p.cell] += p.v;
      ++count[p.cell];
    }
    std::vector<CellOffset> cells(num_cells);
    for (int c = 0; c < num_cells; ++c) {
      if (sum_ss[c] <= 0.0) continue;
      cells[c] = {sum_u[c] / count[c], sum_v[c] / count[c], -sum_sr[c] / sum_ss[c],
                  sum_ss[c] / (scale_ * scale_)};
    }
    return cells;
  }

 private:
  struct Sample {
    float value, slope;
    int pixel;
  };

  // The right image and its x-derivative at each active pixel's plane-induced match (the rows
  // are whole: the pair is rectified).
  void Warp() {
    warped_.clear();
    for (size_t k = 0; k < pixels_.size(); ++k) {
      if (!active_[k]) continue;
      const Pixel& p = pixels_[k];
      const double d = coefficients_(0) * p.u + coefficients_(1) * p.v + coefficients_(2);
      const double x = p.u - d;
      if (!right_.Inside(x)) continue;
      Sample sample;
      sample.pixel = static_cast<int>(k);
      right_.Sample(static_cast<int>(p.v), x, &sample.value, &sample.slope);
      warped_.push_back(sample);
    }
  }

  // Robust σ of the intensity residuals (MAD), fixed after the first iteration.
  double RobustScale() const {
    std::vector<float> residuals;
    residuals.reserve(warped_.size());
    for (const Sample& w : warped_) {
      residuals.push_back(
          static_cast<float>(std::abs(gain_ * w.value + bias_ - pixels_[w.pixel].intensity)));
    }
    std::nth_element(residuals.begin(), residuals.begin() + residuals.size() / 2,
                     residuals.end());
    return std::max(0.5, 1.4826 * residuals[residuals.size() / 2]);
  }

  // Normal equations of the Huber-weighted Gauss–Newton step in (a, b, c, gain, bias): the
  // Jacobian row is (s u, s v, s, value, 1) with s = -gain * slope, so the symmetric 5x5
  // Hessian has 15 distinct sums (accumulated directly, no per-pixel 5x5 products). Returns
  // the mean robust cost at the current state.
  double NormalEquationsStep(Eigen::Matrix<double, 5, 1>* step) const {
    const double huber = 1.345 * scale_;
    double h_uu = 0, h_uv = 0, h_u = 0, h_vv = 0, h_v = 0, h_1 = 0;
    double h_uI = 0, h_vI = 0, h_I = 0, h_u1 = 0, h_v1 = 0, h_11 = 0;
    double h_II = 0, h_Ib = 0, h_bb = 0;
    double g_u = 0, g_v = 0, g_1 = 0, g_I = 0, g_b = 0;
    double cost = 0.0;
    for (const Sample& w : warped_) {
      const Pixel& p = pixels_[w.pixel];
      const double r = gain_ * w.value + bias_ - p.intensity;
      const double abs_r = std::abs(r);
      const double weight = abs_r <= huber ? 1.0 : huber / abs_r;
      cost += abs_r <= huber ? 0.5 * r * r : huber * (abs_r - 0.5 * huber);
      const double sl = -gain_ * w.slope;
      const double u = p.u, v = p.v, value = w.value;
      const double ws = weight * sl, wss = ws * sl;
      h_uu += wss * u * u;
      h_uv += wss * u * v;
      h_u += wss * u;
      h_vv += wss * v * v;
      h_v += wss * v;
      h_1 += wss;
      h_uI += ws * u * value;
      h_vI += ws * v * value;
      h_I += ws * value;
      h_u1 += ws * u;
      h_v1 += ws * v;
      h_11 += ws;
      h_II += weight * value * value;
      h_Ib += weight * value;
      h_bb += weight;
      const double wr = weight * r, wsr = ws * r;
      g_u += wsr * u;
      g_v += wsr * v;
      g_1 += wsr;
      g_I += wr * value;
      g_b += wr;
    }
    Eigen::Matrix<double, 5, 5> hessian;
    hessian << h_uu, h_uv, h_u, h_uI, h_u1,  //
        h_uv, h_vv, h_v, h_vI, h_v1,          //
        h_u, h_v, h_1, h_I, h_11,             //
        h_uI, h_vI, h_I, h_II, h_Ib,          //
        h_u1, h_v1, h_11, h_Ib, h_bb;
    Eigen::Matrix<double, 5, 1> gradient;
    gradient << g_u, g_v, g_1, g_I, g_b;
    *step = -hessian.ldlt().solve(gradient);
    return cost / warped_.size();
  }

  const QuinticSplineRows& right_;
  const std::vector<Pixel> pixels_;
  std::vector<char> active_;
  Eigen::Vector3d coefficients_;
  double gain_ = 1.0, bias_ = 0.0;
  double scale_ = -1.0;
  std::vector<Sample> warped_;
};

// Drops the pixels of cells whose own alignment disagrees with the road's plane (a kerb, a
// verge, a shoulder that falls away, a parked car: whatever is not the carriageway but was
// close enough in disparity to pass the seed's threshold). The plane of all pixels is a
// compromise that such a region has already tilted, so the cells are judged against a least-
// median-of-squares plane through their own offsets (each offset whitened by its standard
// error, so the test adapts to texture and noise): the plane that half the cells agree with
// best, found from `draws` deterministic triples. Cells beyond max_sigma times the robust
// spread about it are dropped. Returns the share of pixels dropped (0 when none, or when more
// than half would be: then there is no dominant plane to keep).
double DropOffPlaneCells(int num_cells, double max_sigma, unsigned seed,
                         PhotometricPlaneFit* fit) {
  std::vector<PhotometricPlaneFit::CellOffset> cells = fit->CellOffsets(num_cells);
  std::vector<int> textured;
  for (int c = 0; c < num_cells; ++c) {
    if (cells[c].information > 0.0) textured.push_back(c);
  }
  const int n = static_cast<int>(textured.size());
  if (n < 20) return 0.0;
  const auto scores = [&](const Eigen::Vector3d& correction, std::vector<double>* z) {
    z->clear();
    for (int c : textured) {
      const auto& cell = cells[c];
      const double predicted = correction(0) * cell.u + correction(1) * cell.v + correction(2);
      z->push_back(std::abs(cell.offset_px - predicted) * std::sqrt(cell.information));
    }
  };
  std::mt19937 random(seed);
  std::uniform_int_distribution<int> pick(0, n - 1);
  constexpr int kDraws = 64;
  double best_median = std::numeric_limits<double>::infinity();
  Eigen::Vector3d best = Eigen::Vector3d::Zero();
  std::vector<double> z;
  for (int draw = 0; draw < kDraws; ++draw) {
    Eigen::Matrix3d a;
    Eigen::Vector3d b;
    for (int row = 0; row < 3; ++row) {
      const auto& cell = cells[textured[pick(random)]];
      a.row(row) << cell.u, cell.v, 1.0;
      b(row) = cell.offset_px;
    }
    // Near-collinear triples (or a repeated cell) say nothing about the slopes.
    if (std::abs(a.determinant()) < 1e3) continue;
    const Eigen::Vector3d correction = a.partialPivLu().solve(b);
    scores(correction, &z);
    std::nth_element(z.begin(), z.begin() + n / 2, z.end());
    if (z[n / 2] < best_median) {
      best_median = z[n / 2];
      best = correction;
    }
  }
  if (!std::isfinite(best_median)) return 0.0;
  // The LMedS scale: median |z| of a unit normal is 0.6745; the factor corrects the small-sample
  // bias of the minimised median (Rousseeuw & Leroy). Not below 1: the offsets' own noise.
  const double sigma = std::max(1.0, 1.4826 * (1.0 + 5.0 / (n - 3)) * best_median);
  std::vector<char> off_plane(num_cells, 0);
  scores(best, &z);
  for (int i = 0; i < n; ++i) off_plane[textured[i]] = z[i] > max_sigma * sigma;
  const std::vector<PhotometricPlaneFit::Pixel>& pixels = fit->pixels();
  std::vector<size_t> dropped;
  for (size_t k = 0; k < pixels.size(); ++k) {
    if (off_plane[pixels[k].cell]) dropped.push_back(k);
  }
  const double share = static_cast<double>(dropped.size()) / pixels.size();
  if (dropped.empty() || share > 0.5) return 0.0;
  for (size_t k : dropped) fit->Deactivate(k);
  return share;
}

// The photometric refinement of RefinePlanePhotometric over the textured grid pixels for which
// keep(u, v, plane disparity) holds.
template <typename Keep>
bool RefinePhotometric(const cv::Mat& left_gray, const cv::Mat& right_gray, const StereoRig& rig,
                       const StereoOptions& options, GroundPlane* plane, const Keep& keep) {
  if (options.photometric_iterations <= 0 || !(plane->distance_m > 0.0)) return false;
  CV_Assert(left_gray.type() == CV_8UC1 && right_gray.type() == CV_8UC1);
  // A light blur widens the convergence basin beyond the asphalt texture's ~1 px grain.
  cv::Mat left, right;
  left_gray.convertTo(left, CV_32F);
  right_gray.convertTo(right, CV_32F);
  cv::GaussianBlur(left, left, cv::Size(5, 5), 1.0);
  cv::GaussianBlur(right, right, cv::Size(5, 5), 1.0);
  cv::Mat gradient_left;
  cv::Scharr(left, gradient_left, CV_32F, 1, 0, 1.0 / 32.0);

  const Eigen::Vector3d start =
      DisparityCoefficientsFromPlane(plane->normal_in_cam, plane->distance_m, rig);
  // Pixels: a grid over the left image, textured along x, and agreeing with the plane.
  std::vector<PhotometricPlaneFit::Pixel> pixels;
  const int stride = std::max(1, options.plane_sample_stride * options.plane_downsample);
  const int cell_px = std::max(1, options.plane_off_plane_cell_px);
  const int cells_x = left.cols / cell_px + 1;
  const int num_cells = cells_x * (left.rows / cell_px + 1);
  constexpr float kMinGradient = 1.0f;  // gray levels per pixel after the blur
  constexpr int kFirstRow = 2;
  for (int v = kFirstRow; v < left.rows - 2; v += stride) {
    for (int u = 2; u < left.cols - 2; u += stride) {
      if (std::abs(gradient_left.at<float>(v, u)) < kMinGradient) continue;
      const double expected = start(0) * u + start(1) * v + start(2);
      if (!keep(u, v, expected)) continue;
      pixels.push_back({static_cast<float>(u), static_cast<float>(v), left.at<float>(v, u),
                        v / cell_px * cells_x + u / cell_px});
    }
  }
  if (pixels.size() < 200) return false;

  const QuinticSplineRows right_spline(right, kFirstRow, stride);
  PhotometricPlaneFit fit(right_spline, std::move(pixels), start);
  double initial_cost = 0.0, cost = 0.0;
  if (!fit.Solve(options.photometric_iterations, rig, &initial_cost, &cost)) return false;
  // Accept only a small, cost-reducing correction of the seed plane: a large jump means the
  // alignment slid into a neighbouring texture period.
  const auto corner_change = [&](const Eigen::Vector3d& coefficients) {
    return std::abs(coefficients(2) - start(2)) +
           std::abs(coefficients(0) - start(0)) * rig.width +
           std::abs(coefficients(1) - start(1)) * rig.height;
  };
  const double max_corner_change = 2.0 * options.ransac_threshold + 0.5;
  if (!(cost <= initial_cost) || corner_change(fit.coefficients()) > max_corner_change) {
    return false;
  }
  Eigen::Vector3d coefficients = fit.coefficients();
  if (options.plane_off_plane_max_sigma > 0.0 &&
      DropOffPlaneCells(num_cells, options.plane_off_plane_max_sigma,
                        static_cast<unsigned>(options.ransac_seed), &fit) > 0.0) {
    // The road's plane alone, from the plane of all pixels; kept only if it converges to a
    // cost-reducing step that stays near the seed.
    double refit_initial_cost = 0.0, refit_cost = 0.0;
    if (fit.Solve(options.photometric_iterations, rig, &refit_initial_cost, &refit_cost) &&
        refit_cost <= refit_initial_cost &&
        corner_change(fit.coefficients()) <= max_corner_change) {
      coefficients = fit.coefficients();
    }
  }
  Eigen::Vector3d normal;
  double distance = 0.0;
  if (!PlaneFromDisparityCoefficients(coefficients, rig, &normal, &distance)) return false;
  plane->normal_in_cam = normal;
  plane->distance_m = distance;
  plane->disparity_coefficients = coefficients;
  return true;
}

}  // namespace

bool PlaneFromDisparityCoefficients(const Eigen::Vector3d& coefficients, const StereoRig& rig,
                                    Eigen::Vector3d* normal_in_cam, double* distance_m) {
  // disparity = (f*b/dist) * (n_away . ray(u, v)) with n_away the normal pointing away from
  // the camera; m below is (f*b/dist) * n_away.
  const Eigen::Vector3d m(coefficients(0) * rig.fx, coefficients(1) * rig.fy,
                          coefficients(2) + coefficients(0) * rig.cx + coefficients(1) * rig.cy);
  const double norm = m.norm();
  if (!(norm > 1e-12) || !m.allFinite()) return false;
  *normal_in_cam = -m / norm;
  *distance_m = rig.fx * rig.baseline_m / norm;
  return true;
}

Eigen::Vector3d DisparityCoefficientsFromPlane(const Eigen::Vector3d& normal_in_cam,
                                               double distance_m, const StereoRig& rig) {
  const Eigen::Vector3d m = -normal_in_cam * (rig.fx * rig.baseline_m / distance_m);
  const double a = m(0) / rig.fx;
  const double b = m(1) / rig.fy;
  return Eigen::Vector3d(a, b, m(2) - a * rig.cx - b * rig.cy);
}

std::vector<DisparitySample> SampleDisparity(const cv::Mat& disparity, int stride) {
  CV_Assert(disparity.type() == CV_32FC1 && stride >= 1);
  std::vector<DisparitySample> samples;
  samples.reserve((disparity.rows / stride + 1) * (disparity.cols / stride + 1));
  for (int v = stride / 2; v < disparity.rows; v += stride) {
    const float* row = disparity.ptr<float>(v);
    for (int u = stride / 2; u < disparity.cols; u += stride) {
      if (row[u] > 0.0f) samples.push_back({static_cast<float>(u), static_cast<float>(v), row[u]});
    }
  }
  return samples;
}

GroundPlane FitGroundPlane(const std::vector<DisparitySample>& samples, const StereoRig& rig,
                           const StereoOptions& options, double valid_ratio) {
  GroundPlane plane;
  plane.valid_ratio = valid_ratio;
  plane.num_samples = static_cast<int>(samples.size());
  if (plane.num_samples < kMinSamples) {
    plane.invalid_reason = "too few valid disparities (" + std::to_string(plane.num_samples) +
                           " samples)";
    return plane;
  }

  // Back-projected points, used by the metric fit and for the reported metric residuals.
  const bool metric = options.plane_space == PlaneFitSpace::kMetric;
  std::vector<Eigen::Vector3d> points;
  if (metric) {
    points.reserve(samples.size());
    for (const DisparitySample& s : samples) points.push_back(rig.Backproject(s.u, s.v, s.disparity));
  }

  // The samples as double arrays: the hypothesis scoring below is the hot loop (ransac_iterations
  // x samples), and contiguous doubles let the compiler vectorise it; the arithmetic is the
  // same as on the float samples (float to double is exact).
  std::vector<double> sample_u, sample_v, sample_d;
  if (!metric) {
    sample_u.reserve(samples.size());
    sample_v.reserve(samples.size());
    sample_d.reserve(samples.size());
    for (const DisparitySample& s : samples) {
      sample_u.push_back(s.u);
      sample_v.push_back(s.v);
      sample_d.push_back(s.disparity);
    }
  }
  const auto count_disparity_inliers = [&](const Eigen::Vector3d& model, double threshold) {
    const double a = model(0), b = model(1), c = model(2);
    const double* u = sample_u.data();
    const double* v = sample_v.data();
    const double* d = sample_d.data();
    int count = 0;
    for (int i = 0; i < plane.num_samples; ++i) {
      count += std::abs(d[i] - (a * u[i] + b * v[i] + c)) < threshold ? 1 : 0;
    }
    return count;
  };
  std::mt19937 random(static_cast<unsigned>(options.ransac_seed));
  std::uniform_int_distribution<int> pick(0, plane.num_samples - 1);
  const double threshold = options.ransac_threshold;
  int best_count = -1;
  Eigen::Vector3d best_model = Eigen::Vector3d::Zero();  // coefficients, or normal
  double best_offset = 0.0;
  int needed_iterations = options.ransac_iterations;
  for (int iteration = 0; iteration < needed_iterations; ++iteration) {
    const int i0 = pick(random), i1 = pick(random), i2 = pick(random);
    if (i0 == i1 || i1 == i2 || i0 == i2) continue;
    Eigen::Vector3d model;
    double offset = 0.0;
    if (metric) {
      if (!PlaneThroughPoints(points[i0], points[i1], points[i2], &model, &offset)) continue;
    } else {
      Eigen::Matrix3d a;
      Eigen::Vector3d d;
      const int ids[3] = {i0, i1, i2};
      for (int r = 0; r < 3; ++r) {
        a.row(r) << samples[ids[r]].u, samples[ids[r]].v, 1.0;
        d(r) = samples[ids[r]].disparity;
      }
      const Eigen::FullPivLU<Eigen::Matrix3d> lu(a);
      if (!lu.isInvertible()) continue;
      model = lu.solve(d);
    }
    int count = 0;
    if (metric) {
      for (int i = 0; i < plane.num_samples; ++i) {
        if (std::abs(model.dot(points[i]) + offset) < threshold) ++count;
      }
    } else {
      count = count_disparity_inliers(model, threshold);
    }
    if (count > best_count) {
      best_count = count;
      best_model = model;
      best_offset = offset;
      needed_iterations = RequiredRansacIterations(count, plane.num_samples,
                                                   options.ransac_confidence,
                                                   options.ransac_iterations);
    }
  }
  if (best_count < 3) {
    plane.invalid_reason = "RANSAC found no plane";
    return plane;
  }

  // Least-squares refinement on the inliers; twice, since the refined plane can gain or lose
  // a few borderline inliers.
  std::vector<int> inliers;
  for (int round = 0; round < 3; ++round) {
    inliers.clear();
    for (int i = 0; i < plane.num_samples; ++i) {
      const double residual =
          metric ? best_model.dot(points[i]) + best_offset
                 : samples[i].disparity -
                       (best_model(0) * samples[i].u + best_model(1) * samples[i].v + best_model(2));
      if (std::abs(residual) < threshold) inliers.push_back(i);
    }
    if (round == 2) break;
    if (metric) {
      Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
      for (int i : inliers) centroid += points[i];
      centroid /= std::max<size_t>(1, inliers.size());
      Eigen::Matrix3d scatter = Eigen::Matrix3d::Zero();
      for (int i : inliers) scatter += (points[i] - centroid) * (points[i] - centroid).transpose();
      const Eigen::JacobiSVD<Eigen::Matrix3d> svd(scatter, Eigen::ComputeFullU);
      best_model = svd.matrixU().col(2);
      best_offset = -best_model.dot(centroid);
    } else if (!SolveDisparityPlane(samples, inliers, &best_model)) {
      break;
    }
  }

  plane.num_inliers = static_cast<int>(inliers.size());
  plane.inlier_ratio = static_cast<double>(plane.num_inliers) / plane.num_samples;
  if (metric) {
    OrientTowardCamera(&best_model, &best_offset);
    plane.normal_in_cam = best_model;
    plane.distance_m = best_offset;
    if (!(plane.distance_m > 0.0)) {
      plane.invalid_reason = "plane passes through the camera";
      return plane;
    }
    plane.disparity_coefficients = DisparityCoefficientsFromPlane(best_model, best_offset, rig);
  } else {
    plane.disparity_coefficients = best_model;
    if (!PlaneFromDisparityCoefficients(best_model, rig, &plane.normal_in_cam,
                                        &plane.distance_m)) {
      plane.invalid_reason = "degenerate disparity plane";
      return plane;
    }
  }
  ComputeMetricResiduals(samples, inliers, rig, &plane);

  if (valid_ratio < options.min_valid_ratio) {
    plane.invalid_reason = Format("valid-pixel ratio", valid_ratio, "below", options.min_valid_ratio);
  } else if (plane.inlier_ratio < options.min_inlier_ratio) {
    plane.invalid_reason = Format("scene not planar enough: inlier ratio", plane.inlier_ratio,
                                  "below", options.min_inlier_ratio);
  } else if (plane.rms_px > options.max_rms_px) {
    plane.invalid_reason =
        Format("plane residual RMS (px)", plane.rms_px, "above", options.max_rms_px);
  } else {
    plane.valid = true;
  }
  return plane;
}

GroundPlane FitGroundPlaneToPoints(const std::vector<Eigen::Vector3d>& points_in_cam,
                                   const StereoOptions& options) {
  GroundPlane plane;
  const int n = static_cast<int>(points_in_cam.size());
  plane.num_samples = n;
  plane.valid_ratio = 1.0;
  if (n < kMinSamples) {
    plane.invalid_reason = "too few points (" + std::to_string(n) + ")";
    return plane;
  }
  std::mt19937 random(static_cast<unsigned>(options.ransac_seed));
  std::uniform_int_distribution<int> pick(0, n - 1);
  int best_count = -1;
  Eigen::Vector3d best_normal(0, 0, -1);
  double best_offset = 0.0;
  for (int iteration = 0; iteration < options.ransac_iterations; ++iteration) {
    Eigen::Vector3d normal;
    double offset = 0.0;
    if (!PlaneThroughPoints(points_in_cam[pick(random)], points_in_cam[pick(random)],
                            points_in_cam[pick(random)], &normal, &offset)) {
      continue;
    }
    int count = 0;
    for (const Eigen::Vector3d& p : points_in_cam) {
      if (std::abs(normal.dot(p) + offset) < options.ransac_threshold) ++count;
    }
    if (count > best_count) {
      best_count = count;
      best_normal = normal;
      best_offset = offset;
    }
  }
  if (best_count < 3) {
    plane.invalid_reason = "RANSAC found no plane";
    return plane;
  }
  std::vector<int> inliers;
  for (int round = 0; round < 3; ++round) {
    inliers.clear();
    for (int i = 0; i < n; ++i) {
      if (std::abs(best_normal.dot(points_in_cam[i]) + best_offset) < options.ransac_threshold) {
        inliers.push_back(i);
      }
    }
    if (round == 2) break;
    Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
    for (int i : inliers) centroid += points_in_cam[i];
    centroid /= std::max<size_t>(1, inliers.size());
    Eigen::Matrix3d scatter = Eigen::Matrix3d::Zero();
    for (int i : inliers) {
      const Eigen::Vector3d q = points_in_cam[i] - centroid;
      scatter += q * q.transpose();
    }
    const Eigen::JacobiSVD<Eigen::Matrix3d> svd(scatter, Eigen::ComputeFullU);
    best_normal = svd.matrixU().col(2);
    best_offset = -best_normal.dot(centroid);
  }
  OrientTowardCamera(&best_normal, &best_offset);
  plane.normal_in_cam = best_normal;
  plane.distance_m = best_offset;
  plane.num_inliers = static_cast<int>(inliers.size());
  plane.inlier_ratio = static_cast<double>(plane.num_inliers) / n;
  double sum = 0.0;
  for (int i : inliers) sum += std::pow(plane.SignedDistance(points_in_cam[i]), 2);
  plane.rms_m = std::sqrt(sum / std::max<size_t>(1, inliers.size()));
  if (plane.inlier_ratio < options.min_inlier_ratio) {
    plane.invalid_reason = Format("scene not planar enough: inlier ratio", plane.inlier_ratio,
                                  "below", options.min_inlier_ratio);
  } else {
    plane.valid = true;
  }
  return plane;
}

bool RefinePlanePhotometric(const cv::Mat& left_gray, const cv::Mat& right_gray,
                            const cv::Mat& disparity_hint, int hint_scale, const StereoRig& rig,
                            const StereoOptions& options, GroundPlane* plane) {
  CV_Assert(disparity_hint.type() == CV_32FC1 && hint_scale >= 1);
  // Pixels of `rig`; a metric fit has no pixel threshold, so one pixel is used.
  const double agree_px =
      options.plane_space == PlaneFitSpace::kDisparity ? options.ransac_threshold : 1.0;
  return RefinePhotometric(left_gray, right_gray, rig, options, plane,
                           [&](int u, int v, double expected) {
                             const int hv = std::min(v / hint_scale, disparity_hint.rows - 1);
                             const float hint = disparity_hint.at<float>(
                                 hv, std::min(u / hint_scale, disparity_hint.cols - 1));
                             return hint > 0.0f &&
                                    std::abs(hint * hint_scale - expected) <= agree_px;
                           });
}

std::vector<DisparitySample> SparseRowMatches(const cv::Mat& left_gray,
                                              const cv::Mat& right_gray, int min_disparity,
                                              int num_disparities, int stride, int radius,
                                              double min_score, int* num_grid_points) {
  CV_Assert(left_gray.type() == CV_8UC1 && right_gray.type() == CV_8UC1 &&
            left_gray.size() == right_gray.size() && stride >= 1 && radius >= 1);
  const int max_disparity = min_disparity + num_disparities - 1;
  const int side = 2 * radius + 1;
  const double n = static_cast<double>(side * side);
  // Below this standard deviation (gray levels) a window is textureless.
  constexpr double kMinStd = 2.0;
  // The best score must beat every candidate outside its +-1 neighbourhood by this much.
  constexpr double kMinMargin = 0.05;
  std::vector<DisparitySample> samples;
  std::vector<double> scores(std::max(0, num_disparities));
  std::vector<float> patch(side * side);
  int grid_points = 0;
  for (int v = stride / 2; v < left_gray.rows; v += stride) {
    if (v - radius < 0 || v + radius >= left_gray.rows) continue;
    for (int u = stride / 2; u < left_gray.cols; u += stride) {
      ++grid_points;
      // The window at every disparity (and +-1 for the parabola) must lie inside the images.
      if (u + radius >= left_gray.cols || u - radius - max_disparity < 0) continue;
      const int first = std::max(min_disparity, 0);
      const int last = std::min(max_disparity, u - radius);
      if (last - first < 2) continue;
      double sum = 0.0, sum_square = 0.0;
      for (int y = -radius, k = 0; y <= radius; ++y) {
        const uint8_t* row = left_gray.ptr<uint8_t>(v + y);
        for (int x = -radius; x <= radius; ++x, ++k) {
          patch[k] = row[u + x];
          sum += row[u + x];
          sum_square += static_cast<double>(row[u + x]) * row[u + x];
        }
      }
      const double mean = sum / n;
      const double variance = sum_square / n - mean * mean;
      if (!(variance > kMinStd * kMinStd)) continue;
      for (float& value : patch) value -= static_cast<float>(mean);
      // ZNCC at every integer disparity of the search range.
      int best = -1;
      for (int d = first; d <= last; ++d) {
        float sum_r = 0.0f, sum_rr = 0.0f, sum_lr = 0.0f;
        for (int y = -radius, k = 0; y <= radius; ++y) {
          const uint8_t* row = right_gray.ptr<uint8_t>(v + y) + (u - d);
          for (int x = -radius; x <= radius; ++x, ++k) {
            const float r = row[x];
            sum_r += r;
            sum_rr += r * r;
            sum_lr += patch[k] * r;
          }
        }
        const double right_variance = sum_rr / n - (sum_r / n) * (sum_r / n);
        const double score = right_variance > 1e-6
                                 ? sum_lr / (n * std::sqrt(variance * right_variance))
                                 : -1.0;
        scores[d - first] = score;
        if (best < 0 || score > scores[best - first]) best = d;
      }
      if (best <= first || best >= last) continue;  // no parabola at the range ends
      const double s0 = scores[best - 1 - first], s1 = scores[best - first],
                   s2 = scores[best + 1 - first];
      if (s1 < min_score) continue;
      bool distinct = true;
      for (int d = first; d <= last && distinct; ++d) {
        if (std::abs(d - best) > 1 && scores[d - first] > s1 - kMinMargin) distinct = false;
      }
      if (!distinct) continue;
      const double curvature = s0 - 2.0 * s1 + s2;
      if (!(curvature < 0.0)) continue;
      const double offset = std::max(-0.5, std::min(0.5, 0.5 * (s0 - s2) / curvature));
      samples.push_back({static_cast<float>(u), static_cast<float>(v),
                         static_cast<float>(best + offset)});
    }
  }
  if (num_grid_points != nullptr) *num_grid_points = grid_points;
  return samples;
}

bool RefinePlanePhotometricSparse(const cv::Mat& left_gray, const cv::Mat& right_gray,
                                  const std::vector<DisparitySample>& samples, int stride,
                                  const StereoRig& rig, const StereoOptions& options,
                                  GroundPlane* plane) {
  CV_Assert(stride >= 1);
  // Grid cells whose sample agrees with the plane: the photometric step uses their pixels
  // only, as the dense path uses the pixels whose SGBM disparity agrees.
  const int cells_x = left_gray.cols / stride + 1, cells_y = left_gray.rows / stride + 1;
  std::vector<uint8_t> on_plane(static_cast<size_t>(cells_x) * cells_y, 0);
  const Eigen::Vector3d& k = plane->disparity_coefficients;
  for (const DisparitySample& s : samples) {
    if (std::abs(s.disparity - (k(0) * s.u + k(1) * s.v + k(2))) < options.ransac_threshold) {
      on_plane[static_cast<int>(s.v) / stride * cells_x + static_cast<int>(s.u) / stride] = 1;
    }
  }
  return RefinePhotometric(left_gray, right_gray, rig, options, plane,
                           [&](int u, int v, double) {
                             return on_plane[v / stride * cells_x + u / stride] != 0;
                           });
}

StereoRig DownsampleRig(const StereoRig& rig, int factor) {
  StereoRig small = rig;
  if (factor <= 1) return small;
  small.width = rig.width / factor;
  small.height = rig.height / factor;
  small.fx = rig.fx / factor;
  small.fy = rig.fy / factor;
  // Pixel j of the small image averages full pixels factor*j .. factor*j + factor - 1.
  small.cx = (rig.cx - 0.5 * (factor - 1)) / factor;
  small.cy = (rig.cy - 0.5 * (factor - 1)) / factor;
  return small;
}

}  // namespace pavemap
