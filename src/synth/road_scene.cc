#include "synth/road_scene.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <stdexcept>

#include "core/error.h"
#include "core/json_fields.h"
#include "synth/noise.h"

namespace pavemap {

using synth_internal::FloorDiv;
using synth_internal::HashUnit;
using synth_internal::Rng;
using synth_internal::SmoothStep;

namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kTwoPi = 2.0 * kPi;
// Kerb ramps at both ends of a segment (m), so the step never has a face across the road.
constexpr double kKerbRampM = 1.5;
constexpr double kCrownRadiusM = 0.4;
constexpr double kGutterM = 0.15;      // asphalt between edge of lane and kerb line
constexpr double kKerbStoneM = 0.15;   // concrete kerb stone width behind the kerb line
constexpr double kVergeM = 2.2;        // paved verge behind the kerb stone
constexpr double kGravelM = 0.8;       // gravel band of an unkerbed shoulder
constexpr double kShoulderSlope = 0.04;
constexpr double kShoulderDropWidthM = 2.0;

// Seeds of the independent noise fields (xor-ed with the scene seed).
enum NoiseField : uint64_t {
  kStoneFine = 11,
  kStoneCoarse = 12,
  kStoneToneFine = 13,
  kStoneToneCoarse = 14,
  kBinder = 15,
  kLarge = 16,
  kVeryLarge = 17,
  kWear = 18,
  kRough = 19,
  kGrass = 20,
  kGravel = 21,
  kPhotoCell = 22,
  kShoulderCell = 23,
};

// A lattice value-noise field sampled at the texels of one chunk raster. Lattice points sit on
// global texel indices that are multiples of `spacing`, so neighbouring chunks agree exactly.
class LatticeField {
 public:
  LatticeField(int64_t row0, int64_t col0, int rows, int cols, int spacing, uint64_t seed)
      : rows_(rows), cols_(cols) {
    i0_ = FloorDiv(row0, spacing);
    j0_ = FloorDiv(col0, spacing);
    const int64_t i1 = FloorDiv(row0 + rows - 1, spacing) + 1;
    const int64_t j1 = FloorDiv(col0 + cols - 1, spacing) + 1;
    ni_ = static_cast<int>(i1 - i0_ + 1);
    nj_ = static_cast<int>(j1 - j0_ + 1);
    lattice_.resize(static_cast<size_t>(ni_) * nj_);
    for (int a = 0; a < ni_; ++a) {
      for (int b = 0; b < nj_; ++b) {
        lattice_[static_cast<size_t>(a) * nj_ + b] =
            static_cast<float>(HashUnit(i0_ + a, j0_ + b, seed));
      }
    }
    auto fill = [spacing](int64_t start, int n, int64_t base, std::vector<int>* index,
                          std::vector<float>* weight) {
      index->resize(n);
      weight->resize(n);
      for (int k = 0; k < n; ++k) {
        const int64_t g = start + k;
        const int64_t cell = FloorDiv(g, spacing);
        const double t = static_cast<double>(g - cell * spacing) / spacing;
        (*index)[k] = static_cast<int>(cell - base);
        (*weight)[k] = static_cast<float>(t * t * t * (t * (t * 6.0 - 15.0) + 10.0));
      }
    };
    fill(row0, rows, i0_, &row_index_, &row_weight_);
    fill(col0, cols, j0_, &col_index_, &col_weight_);
  }

  float operator()(int r, int c) const {
    const int a = row_index_[r];
    const int b = col_index_[c];
    const float wr = row_weight_[r];
    const float wc = col_weight_[c];
    const float* p0 = &lattice_[static_cast<size_t>(a) * nj_ + b];
    const float* p1 = p0 + nj_;
    const float top = p0[0] + (p0[1] - p0[0]) * wc;
    const float bottom = p1[0] + (p1[1] - p1[0]) * wc;
    return top + (bottom - top) * wr;
  }

 private:
  int rows_, cols_;
  int64_t i0_, j0_;
  int ni_ = 0, nj_ = 0;
  std::vector<float> lattice_;
  std::vector<int> row_index_, col_index_;
  std::vector<float> row_weight_, col_weight_;
};

// Samples a gray float image with mirrored borders, bilinear.
float SampleReflect(const cv::Mat& image, double u, double v) {
  const int w = image.cols;
  const int h = image.rows;
  auto reflect = [](double x, int n) {
    const double period = 2.0 * (n - 1);
    x = std::fmod(x, period);
    if (x < 0) x += period;
    return x > n - 1 ? period - x : x;
  };
  u = reflect(u, w);
  v = reflect(v, h);
  const int u0 = std::min(static_cast<int>(u), w - 2);
  const int v0 = std::min(static_cast<int>(v), h - 2);
  const float fu = static_cast<float>(u - u0);
  const float fv = static_cast<float>(v - v0);
  const float* r0 = image.ptr<float>(v0);
  const float* r1 = image.ptr<float>(v0 + 1);
  const float top = r0[u0] + (r0[u0 + 1] - r0[u0]) * fu;
  const float bottom = r1[u0] + (r1[u0 + 1] - r1[u0]) * fu;
  return top + (bottom - top) * fv;
}

// Partition-of-unity weight of cell `i` (size `cell`, seam blend band `band`) at x.
inline double CellWeight(double x, int64_t i, double cell, double band) {
  const double lo = std::clamp((x - (i * cell - 0.5 * band)) / band, 0.0, 1.0);
  const double hi = std::clamp((((i + 1) * cell + 0.5 * band) - x) / band, 0.0, 1.0);
  return lo * hi;
}

// A photograph normalised for tiling: gray, resampled to texel scale, divided by its own
// low-pass so shading and exposure differences do not show as seams (mean 1).
cv::Mat PreparePhoto(const std::string& path, double photo_width_m) {
  cv::Mat gray = cv::imread(path, cv::IMREAD_GRAYSCALE);
  if (gray.empty()) ThrowInputError(path, "cannot read the texture image");
  cv::Mat image;
  gray.convertTo(image, CV_32F, 1.0 / 255.0);
  const double scale = photo_width_m / image.cols / RoadScene::kTexelM;
  cv::resize(image, image, cv::Size(), scale, scale, cv::INTER_AREA);
  cv::Mat low;
  const double sigma = 0.15 / RoadScene::kTexelM;
  cv::GaussianBlur(image, low, cv::Size(0, 0), sigma, sigma, cv::BORDER_REFLECT);
  cv::max(low, 0.02, low);
  cv::divide(image, low, image);
  // Equal contrast for every photo (relative standard deviation 0.38), so tiles of different
  // photographs do not show as patches of different roughness. 0.38 is the contrast of the
  // procedural asphalt at the same scale.
  cv::Scalar mean, stddev;
  cv::meanStdDev(image, mean, stddev);
  image = (image - mean[0]) * (0.38 / std::max(stddev[0], 1e-3)) + 1.0;
  return image;
}

}  // namespace

const char* ToString(SurfaceClass surface_class) {
  switch (surface_class) {
    case SurfaceClass::kAsphalt: return "asphalt";
    case SurfaceClass::kPothole: return "pothole";
    case SurfaceClass::kCrack: return "crack";
    case SurfaceClass::kPatch: return "patch";
    case SurfaceClass::kMarking: return "marking";
    case SurfaceClass::kShoulder: return "shoulder";
    case SurfaceClass::kKerb: return "kerb";
  }
  return "unknown";
}

void RoadSceneOptions::Check() const {
  auto positive = [](const char* field, double value) {
    if (!(value > 0.0) || !std::isfinite(value)) {
      throw std::invalid_argument(std::string("field '") + field +
                                  "': expected a positive number");
    }
  };
  auto non_negative = [](const char* field, double value) {
    if (!(value >= 0.0) || !std::isfinite(value)) {
      throw std::invalid_argument(std::string("field '") + field +
                                  "': expected a number >= 0");
    }
  };
  positive("road_half_width_m", road_half_width_m);
  if (road_half_width_m > 6.0) {
    throw std::invalid_argument("field 'road_half_width_m': expected at most 6 m");
  }
  non_negative("cross_slope", cross_slope);
  if (std::abs(grade) > 0.1) throw std::invalid_argument("field 'grade': expected |grade| <= 0.1");
  if (!(vertical_profile_scale >= 0.0 && vertical_profile_scale <= 5.0)) {
    throw std::invalid_argument("field 'vertical_profile_scale': expected a value in [0, 5]");
  }
  if (!(min_curve_radius_m >= 20.0)) {
    throw std::invalid_argument("field 'min_curve_radius_m': expected >= 20 m");
  }
  non_negative("kerb_height_m", kerb_height_m);
  if (kerb_height_m > 0.3) throw std::invalid_argument("field 'kerb_height_m': expected <= 0.3 m");
  if (!(kerb_fraction >= 0.0 && kerb_fraction <= 1.0)) {
    throw std::invalid_argument("field 'kerb_fraction': expected a value in [0, 1]");
  }
  non_negative("potholes_per_100m", potholes_per_100m);
  non_negative("cracks_per_100m", cracks_per_100m);
  non_negative("patches_per_100m", patches_per_100m);
  if (!(sun_elevation_deg > 5.0 && sun_elevation_deg <= 90.0)) {
    throw std::invalid_argument("field 'sun_elevation_deg': expected a value in (5, 90]");
  }
  if (!(texture_prefilter_m <= 0.012)) {
    throw std::invalid_argument("field 'texture_prefilter_m': expected at most 0.012 m (< 0: auto)");
  }
  if (!(raster_half_width_m <= 30.0)) {
    throw std::invalid_argument("field 'raster_half_width_m': expected at most 30 m (< 0: auto)");
  }
  if (!(ambient >= 0.0 && ambient <= 1.0)) {
    throw std::invalid_argument("field 'ambient': expected a value in [0, 1]");
  }
}

nlohmann::ordered_json RoadSceneOptionsToJson(const RoadSceneOptions& options) {
  nlohmann::ordered_json j;
  j["road_half_width_m"] = options.road_half_width_m;
  j["cross_slope"] = options.cross_slope;
  j["grade"] = options.grade;
  j["vertical_profile_scale"] = options.vertical_profile_scale;
  j["min_curve_radius_m"] = options.min_curve_radius_m;
  j["kerb_height_m"] = options.kerb_height_m;
  j["kerb_fraction"] = options.kerb_fraction;
  j["potholes_per_100m"] = options.potholes_per_100m;
  j["cracks_per_100m"] = options.cracks_per_100m;
  j["patches_per_100m"] = options.patches_per_100m;
  j["lane_markings"] = options.lane_markings;
  j["texture_dir"] = options.texture_dir;
  j["texture_prefilter_m"] = options.texture_prefilter_m;
  j["raster_half_width_m"] = options.raster_half_width_m;
  j["sun_elevation_deg"] = options.sun_elevation_deg;
  j["ambient"] = options.ambient;
  return j;
}

void RoadSceneOptionsFromJson(const nlohmann::json& json, const std::string& context,
                              RoadSceneOptions* options) {
  JsonObjectReader reader(json, context);
  reader.Read("road_half_width_m", &options->road_half_width_m);
  reader.Read("cross_slope", &options->cross_slope);
  reader.Read("grade", &options->grade);
  reader.Read("vertical_profile_scale", &options->vertical_profile_scale);
  reader.Read("min_curve_radius_m", &options->min_curve_radius_m);
  reader.Read("kerb_height_m", &options->kerb_height_m);
  reader.Read("kerb_fraction", &options->kerb_fraction);
  reader.Read("potholes_per_100m", &options->potholes_per_100m);
  reader.Read("cracks_per_100m", &options->cracks_per_100m);
  reader.Read("patches_per_100m", &options->patches_per_100m);
  reader.Read("lane_markings", &options->lane_markings);
  reader.Read("texture_dir", &options->texture_dir);
  reader.Read("texture_prefilter_m", &options->texture_prefilter_m);
  reader.Read("raster_half_width_m", &options->raster_half_width_m);
  reader.Read("sun_elevation_deg", &options->sun_elevation_deg);
  reader.Read("ambient", &options->ambient);
  reader.Finish();
}

// ---------------------------------------------------------------------------------------------
// Textures from photographs.

struct RoadScene::Scratch {
  cv::Mat height, relief, albedo, klass, shaded, mask, shadow;
};

struct RoadScene::Textures {
  std::vector<cv::Mat> asphalt;  // normalised photos, mean 1
  cv::Mat grass, gravel, brick;  // normalised shoulder textures, mean 1
};

// ---------------------------------------------------------------------------------------------

RoadScene::RoadScene(const RoadSceneOptions& options, uint64_t seed, double s_min_m,
                     double s_max_m)
    : options_(options), seed_(seed) {
  options_.Check();
  const double half_width = options_.raster_half_width_m > 0.0 ? options_.raster_half_width_m : 12.0;
  half_cols_ = static_cast<int>(std::ceil(std::max(half_width, options_.road_half_width_m + 1.0) / kTexelM));
  Rng rng(seed ^ 0x726f6164ULL);
  road_yaw_rad_ = rng.Uniform(-kPi, kPi);
  road_cos_ = std::cos(road_yaw_rad_);
  road_sin_ = std::sin(road_yaw_rad_);
  lateral_amplitude_ = {rng.Uniform(8.0, 20.0), rng.Uniform(1.0, 4.0)};
  lateral_wavenumber_ = {kTwoPi / rng.Uniform(250.0, 450.0), kTwoPi / rng.Uniform(80.0, 150.0)};
  lateral_phase_ = {rng.Uniform(0.0, kTwoPi), rng.Uniform(0.0, kTwoPi)};
  // |F''| <= sum a k^2 bounds the curvature; scale the amplitudes to keep the radius.
  double max_curvature = 0.0;
  for (int i = 0; i < 2; ++i) {
    max_curvature += lateral_amplitude_[i] * lateral_wavenumber_[i] * lateral_wavenumber_[i];
  }
  const double allowed = 0.95 / options_.min_curve_radius_m;
  if (max_curvature > allowed) {
    for (double& a : lateral_amplitude_) a *= allowed / max_curvature;
  }
  lateral_offset_ = 0.0;
  lateral_offset_ = CentrelineY(0.0);
  vertical_amplitude_ = rng.Uniform(0.3, 0.8) * options_.vertical_profile_scale;
  vertical_wavenumber_ = kTwoPi / rng.Uniform(150.0, 300.0);
  vertical_phase_ = rng.Uniform(0.0, kTwoPi);
  vertical_offset_ = 0.0;
  vertical_offset_ = ProfileZ(0.0);

  const double sun_azimuth = rng.Uniform(-kPi, kPi);
  const double elevation = options_.sun_elevation_deg * kPi / 180.0;
  sun_direction_enu_ = Eigen::Vector3d(std::cos(elevation) * std::cos(sun_azimuth),
                                       std::cos(elevation) * std::sin(sun_azimuth),
                                       std::sin(elevation));

  BuildArcLengthTable(std::min(s_min_m, 0.0) - 200.0, std::max(s_max_m, 0.0) + 200.0);
  LayOutDamage(s_min_m, s_max_m);

  if (!options_.texture_dir.empty()) {
    namespace fs = std::filesystem;
    textures_ = std::make_unique<Textures>();
    const fs::path asphalt_dir = fs::path(options_.texture_dir) / "asphalt";
    if (!fs::is_directory(asphalt_dir)) {
      ThrowInputError(options_.texture_dir, "expected a subdirectory 'asphalt' of photographs");
    }
    std::vector<std::string> files;
    for (const auto& entry : fs::directory_iterator(asphalt_dir)) {
      const std::string ext = entry.path().extension().string();
      if (ext == ".jpg" || ext == ".jpeg" || ext == ".png" || ext == ".JPG") {
        files.push_back(entry.path().string());
      }
    }
    std::sort(files.begin(), files.end());  // directory order is not deterministic
    if (files.empty()) ThrowInputError(asphalt_dir.string(), "no .jpg/.png photographs found");
    textures_->asphalt.resize(files.size());
    cv::parallel_for_(cv::Range(0, static_cast<int>(files.size())), [&](const cv::Range& range) {
      for (int i = range.start; i < range.end; ++i) {
        textures_->asphalt[i] = PreparePhoto(files[i], 1.5);
      }
    });
    const fs::path shoulder_dir = fs::path(options_.texture_dir) / "shoulder";
    auto load_optional = [&](const char* name, double width_m) {
      const fs::path path = shoulder_dir / name;
      return fs::exists(path) ? PreparePhoto(path.string(), width_m) : cv::Mat();
    };
    textures_->grass = load_optional("grass.png", 1.0);
    textures_->gravel = load_optional("gravel.png", 0.8);
    textures_->brick = load_optional("brick.png", 1.6);
  }
}

RoadScene::~RoadScene() = default;

double RoadScene::CentrelineY(double x) const {
  return lateral_amplitude_[0] * std::sin(lateral_wavenumber_[0] * x + lateral_phase_[0]) +
         lateral_amplitude_[1] * std::sin(lateral_wavenumber_[1] * x + lateral_phase_[1]) -
         lateral_offset_;
}

double RoadScene::CentrelineSlope(double x) const {
  return lateral_amplitude_[0] * lateral_wavenumber_[0] *
             std::cos(lateral_wavenumber_[0] * x + lateral_phase_[0]) +
         lateral_amplitude_[1] * lateral_wavenumber_[1] *
             std::cos(lateral_wavenumber_[1] * x + lateral_phase_[1]);
}

double RoadScene::CentrelineCurvatureTerm(double x) const {
  return -lateral_amplitude_[0] * lateral_wavenumber_[0] * lateral_wavenumber_[0] *
             std::sin(lateral_wavenumber_[0] * x + lateral_phase_[0]) -
         lateral_amplitude_[1] * lateral_wavenumber_[1] * lateral_wavenumber_[1] *
             std::sin(lateral_wavenumber_[1] * x + lateral_phase_[1]);
}

double RoadScene::ProfileZ(double x) const {
  return options_.grade * x +
         vertical_amplitude_ * std::sin(vertical_wavenumber_ * x + vertical_phase_) -
         vertical_offset_;
}

double RoadScene::ProfileSlope(double x) const {
  return options_.grade + vertical_amplitude_ * vertical_wavenumber_ *
                              std::cos(vertical_wavenumber_ * x + vertical_phase_);
}

double RoadScene::ProfileSecond(double x) const {
  return -vertical_amplitude_ * vertical_wavenumber_ * vertical_wavenumber_ *
         std::sin(vertical_wavenumber_ * x + vertical_phase_);
}

Eigen::Vector2d RoadScene::RoadFromEnu(double x, double y) const {
  return Eigen::Vector2d(road_cos_ * x + road_sin_ * y, -road_sin_ * x + road_cos_ * y);
}

Eigen::Vector2d RoadScene::EnuFromRoad(double x_road, double y_road) const {
  return Eigen::Vector2d(road_cos_ * x_road - road_sin_ * y_road,
                         road_sin_ * x_road + road_cos_ * y_road);
}

double RoadScene::HeadingAt(double x_road) const {
  return road_yaw_rad_ + std::atan(CentrelineSlope(x_road));
}

void RoadScene::BuildArcLengthTable(double x_min, double x_max) {
  table_inv_dx_ = 1.0 / table_dx_;
  const int i_zero = static_cast<int>(std::lround(-x_min / table_dx_));
  table_x0_ = -i_zero * table_dx_;
  const int n = static_cast<int>(std::ceil((x_max - table_x0_) / table_dx_)) + 2;
  table_.assign(n, TableNode{0.0, 0.0, 0.0, 0.0});
  auto speed = [this](double x) {
    const double slope = CentrelineSlope(x);
    return std::sqrt(1.0 + slope * slope);
  };
  // Trapezoid rule from x = 0 so that s(0) = 0 exactly.
  for (int i = i_zero + 1; i < n; ++i) {
    const double x = table_x0_ + i * table_dx_;
    table_[i].s = table_[i - 1].s + 0.5 * table_dx_ * (speed(x - table_dx_) + speed(x));
  }
  for (int i = i_zero - 1; i >= 0; --i) {
    const double x = table_x0_ + i * table_dx_;
    table_[i].s = table_[i + 1].s - 0.5 * table_dx_ * (speed(x) + speed(x + table_dx_));
  }
  for (int i = 0; i < n; ++i) {
    const double x = table_x0_ + i * table_dx_;
    table_[i].y = CentrelineY(x);
    table_[i].slope = CentrelineSlope(x);
    table_[i].z = ProfileZ(x);
  }
}

double RoadScene::ArcLength(double x) const {
  int i;
  double t;
  TableIndex(x, &i, &t);
  return table_[i].s + (table_[i + 1].s - table_[i].s) * t;
}

RoadCoordinates RoadScene::Coordinates(double x, double y) const {
  const Eigen::Vector2d road = RoadFromEnu(x, y);
  int i;
  double t;
  TableIndex(road.x(), &i, &t);
  const TableNode& a = table_[i];
  const TableNode& b = table_[i + 1];
  const double f0 = a.y + (b.y - a.y) * t;
  const double f1 = a.slope + (b.slope - a.slope) * t;
  const double e = road.y() - f0;
  const double norm2 = 1.0 + f1 * f1;
  RoadCoordinates rc;
  // One Newton step towards the foot of the perpendicular; d is the distance along the
  // normal. Both are smooth functions of (x, y), which is all the scene needs of them.
  rc.foot_x = road.x() + e * f1 / norm2;
  rc.d = e / std::sqrt(norm2);
  rc.s = ArcLength(rc.foot_x);
  return rc;
}

Eigen::Vector2d RoadScene::EnuFromRoadCoordinates(double s, double d) const {
  // Invert the arc length by bisection, then place the point along the normal and polish it
  // with Newton steps on Coordinates() so the two agree to well below a millimetre.
  double lo = table_x0_;
  double hi = table_x0_ + table_dx_ * (table_.size() - 1);
  for (int it = 0; it < 60; ++it) {
    const double mid = 0.5 * (lo + hi);
    if (ArcLength(mid) < s) lo = mid; else hi = mid;
  }
  const double x = 0.5 * (lo + hi);
  const double f1 = CentrelineSlope(x);
  const double norm = std::sqrt(1.0 + f1 * f1);
  Eigen::Vector2d road(x - d * f1 / norm, CentrelineY(x) + d / norm);
  Eigen::Vector2d enu = EnuFromRoad(road.x(), road.y());
  for (int it = 0; it < 4; ++it) {
    const RoadCoordinates rc = Coordinates(enu.x(), enu.y());
    const double heading = HeadingAt(rc.foot_x);
    const Eigen::Vector2d e_s(std::cos(heading), std::sin(heading));
    const Eigen::Vector2d e_d(-std::sin(heading), std::cos(heading));
    enu += (s - rc.s) * e_s + (d - rc.d) * e_d;
  }
  return enu;
}

double RoadScene::KerbHeightAt(double s) const {
  for (const KerbSegment& kerb : kerbs_) {
    if (s <= kerb.s_begin_m || s >= kerb.s_end_m) continue;
    const double ramp = std::min(SmoothStep(kerb.s_begin_m, kerb.s_begin_m + kKerbRampM, s),
                                 SmoothStep(kerb.s_end_m, kerb.s_end_m - kKerbRampM, s));
    return options_.kerb_height_m * ramp;
  }
  return 0.0;
}

bool RoadScene::HasKerbBetween(double s_a, double s_b) const {
  if (s_a > s_b) std::swap(s_a, s_b);
  for (const KerbSegment& kerb : kerbs_) {
    if (s_b > kerb.s_begin_m && s_a < kerb.s_end_m) return true;
  }
  return false;
}

double RoadScene::CrossHeight(double d, double kerb, int kerb_side) const {
  const double w = options_.road_half_width_m;
  const double cs = options_.cross_slope;
  const double ad = std::abs(d);
  auto crown = [&](double distance) {
    return -cs * (std::sqrt(distance * distance + kCrownRadiusM * kCrownRadiusM) - kCrownRadiusM);
  };
  if (ad <= w) return crown(ad);
  const double shoulder = crown(w) - kShoulderSlope * std::min(ad - w, kShoulderDropWidthM);
  // Right-hand side: a kerb step where a kerb segment is, else the same shoulder.
  if (d > 0.0 || kerb <= 0.0) return shoulder;
  const double kerb_line = -kerb_line_d();
  const bool raised = kerb_side > 0 || (kerb_side == 0 && ad > kerb_line);
  const double fraction = kerb / std::max(options_.kerb_height_m, 1e-9);
  if (!raised) {
    // Road side of the kerb line: the gutter continues the camber (extended flat past the
    // line, which only the kerb-face test asks for).
    const double gutter = crown(std::min(ad, kerb_line));
    return fraction * gutter + (1.0 - fraction) * shoulder;
  }
  // The verge behind the kerb rises gently away from the road; blended with the shoulder by
  // the ramp fraction so that the kerb ends merge into the shoulder without a seam.
  const double verge = crown(kerb_line) + 0.02 * std::min(ad - kerb_line, kVergeM);
  return kerb + fraction * verge + (1.0 - fraction) * shoulder;
}

double RoadScene::BaseHeight(const RoadCoordinates& rc, int kerb_side) const {
  const double kerb = rc.d < 0.0 ? KerbHeightAt(rc.s) : 0.0;
  int i;
  double t;
  TableIndex(rc.foot_x, &i, &t);
  const double profile = table_[i].z + (table_[i + 1].z - table_[i].z) * t;
  return profile + CrossHeight(rc.d, kerb, kerb_side);
}

// ---------------------------------------------------------------------------------------------
// Damage layout.

void RoadScene::LayOutDamage(double s_min, double s_max) {
  Rng rng(seed_ ^ 0x64616d61ULL);
  const double length = std::max(0.0, s_max - s_min);
  const double w = options_.road_half_width_m;
  auto count = [&](double per_100m) {
    const double expected = per_100m * length / 100.0;
    int n = static_cast<int>(std::floor(expected));
    if (rng.Unit() < expected - n) ++n;
    return n;
  };
  const int num_potholes = count(options_.potholes_per_100m);
  for (int i = 0; i < num_potholes; ++i) {
    Pothole p;
    p.id = i;
    p.s_m = rng.Uniform(s_min, s_max);
    p.semi_axis_a_m = rng.Uniform(0.10, 0.40);
    p.semi_axis_b_m = p.semi_axis_a_m * rng.Uniform(0.5, 1.0);
    p.d_m = rng.Uniform(-w + 0.3 + p.semi_axis_a_m, w - 0.3 - p.semi_axis_a_m);
    p.orientation_rad = rng.Uniform(-kPi / 2, kPi / 2);
    p.depth_m = rng.Uniform(0.02, 0.08);
    potholes_.push_back(p);
  }
  const int num_crack_systems = count(options_.cracks_per_100m);
  int crack_id = 0;
  for (int i = 0; i < num_crack_systems; ++i) {
    // A crack system: a main crack from a random walk, with branches leaving it.
    struct Seed {
      Eigen::Vector2d start;
      double heading, length, width;
    };
    std::vector<Seed> pending;
    const bool longitudinal = rng.Unit() < 0.4;
    pending.push_back({Eigen::Vector2d(rng.Uniform(s_min, s_max), rng.Uniform(-w + 0.2, w - 0.2)),
                       longitudinal ? rng.Uniform(-0.3, 0.3) : rng.Uniform(-kPi, kPi),
                       rng.Uniform(0.6, 3.5), rng.Uniform(0.004, 0.015)});
    int branches = 0;
    while (!pending.empty()) {
      const Seed seed = pending.back();
      pending.pop_back();
      Crack crack;
      crack.id = crack_id++;
      crack.width_m = seed.width;
      crack.depth_m = std::min(0.01, 0.6 * seed.width + rng.Uniform(0.0, 0.003));
      Eigen::Vector2d point = seed.start;
      double heading = seed.heading;
      crack.polyline_sd.push_back(point);
      double travelled = 0.0;
      while (travelled < seed.length) {
        const double step = rng.Uniform(0.02, 0.05);
        heading += rng.Normal() * 0.25;
        point += step * Eigen::Vector2d(std::cos(heading), std::sin(heading));
        if (std::abs(point.y()) > w - 0.05) break;
        crack.polyline_sd.push_back(point);
        travelled += step;
        if (branches < 6 && seed.width > 0.005 && rng.Unit() < 0.03) {
          ++branches;
          pending.push_back({point, heading + (rng.Unit() < 0.5 ? 1 : -1) * rng.Uniform(0.5, 1.3),
                             seed.length * rng.Uniform(0.2, 0.5), seed.width * 0.6});
        }
      }
      if (crack.polyline_sd.size() >= 2) cracks_.push_back(std::move(crack));
    }
  }
  const int num_patches = count(options_.patches_per_100m);
  for (int i = 0; i < num_patches; ++i) {
    Patch p;
    p.id = i;
    const double len = rng.Uniform(0.8, 3.0);
    const double wid = rng.Uniform(0.6, 2.5);
    p.s_min_m = rng.Uniform(s_min, s_max);
    p.s_max_m = p.s_min_m + len;
    p.d_min_m = rng.Uniform(-w + 0.1, w - 0.1 - wid);
    p.d_max_m = p.d_min_m + wid;
    p.tone = rng.Unit() < 0.5 ? rng.Uniform(0.6, 0.8) : rng.Uniform(1.15, 1.35);
    patches_.push_back(p);
  }
  // Kerb segments on the right-hand side covering about kerb_fraction of the road.
  if (options_.kerb_fraction > 0.0 && options_.kerb_height_m > 0.0) {
    double s = s_min - 30.0 + rng.Uniform(0.0, 20.0);
    while (s < s_max + 30.0) {
      const double on = rng.Uniform(20.0, 60.0) * options_.kerb_fraction;
      const double off = rng.Uniform(20.0, 60.0) * (1.0 - options_.kerb_fraction);
      if (on > 2.0 * kKerbRampM) kerbs_.push_back({s, s + on});
      s += on + std::max(off, 0.5);
    }
  }
}

nlohmann::ordered_json RoadScene::DamageToJson(double s_min, double s_max) const {
  nlohmann::ordered_json j;
  j["coordinates"] =
      "ENU metres about groundtruth/origin.json; s/d: arc length along the road centreline "
      "and offset to its left";
  nlohmann::ordered_json holes = nlohmann::ordered_json::array();
  for (const Pothole& p : potholes_) {
    if (p.s_m < s_min || p.s_m > s_max) continue;
    const Eigen::Vector2d centre = EnuFromRoadCoordinates(p.s_m, p.d_m);
    RoadCoordinates rc = Coordinates(centre.x(), centre.y());
    const double heading = HeadingAt(rc.foot_x);
    nlohmann::ordered_json h;
    h["id"] = p.id;
    h["centre_enu_m"] = {centre.x(), centre.y(), BaseHeight(rc)};
    h["centre_sd_m"] = {p.s_m, p.d_m};
    h["semi_axes_m"] = {p.semi_axis_a_m, p.semi_axis_b_m};
    h["orientation_enu_rad"] = std::remainder(heading + p.orientation_rad, kTwoPi);
    h["depth_m"] = p.depth_m;
    holes.push_back(h);
  }
  j["potholes"] = holes;
  nlohmann::ordered_json cracks = nlohmann::ordered_json::array();
  for (const Crack& c : cracks_) {
    if (c.polyline_sd.front().x() < s_min || c.polyline_sd.front().x() > s_max) continue;
    nlohmann::ordered_json cj;
    cj["id"] = c.id;
    cj["width_m"] = c.width_m;
    cj["depth_m"] = c.depth_m;
    nlohmann::ordered_json line = nlohmann::ordered_json::array();
    for (const Eigen::Vector2d& sd : c.polyline_sd) {
      const Eigen::Vector2d p = EnuFromRoadCoordinates(sd.x(), sd.y());
      line.push_back({p.x(), p.y()});
    }
    cj["polyline_enu_m"] = line;
    cracks.push_back(cj);
  }
  j["cracks"] = cracks;
  nlohmann::ordered_json patches = nlohmann::ordered_json::array();
  for (const Patch& p : patches_) {
    if (p.s_min_m < s_min || p.s_min_m > s_max) continue;
    nlohmann::ordered_json pj;
    pj["id"] = p.id;
    pj["s_range_m"] = {p.s_min_m, p.s_max_m};
    pj["d_range_m"] = {p.d_min_m, p.d_max_m};
    nlohmann::ordered_json corners = nlohmann::ordered_json::array();
    for (const auto& sd : {Eigen::Vector2d(p.s_min_m, p.d_min_m), Eigen::Vector2d(p.s_max_m, p.d_min_m),
                           Eigen::Vector2d(p.s_max_m, p.d_max_m), Eigen::Vector2d(p.s_min_m, p.d_max_m)}) {
      const Eigen::Vector2d c = EnuFromRoadCoordinates(sd.x(), sd.y());
      corners.push_back({c.x(), c.y()});
    }
    pj["corners_enu_m"] = corners;
    patches.push_back(pj);
  }
  j["patches"] = patches;
  nlohmann::ordered_json kerbs = nlohmann::ordered_json::array();
  for (const KerbSegment& k : kerbs_) {
    if (k.s_end_m < s_min || k.s_begin_m > s_max) continue;
    kerbs.push_back({{"s_range_m", {k.s_begin_m, k.s_end_m}},
                     {"d_m", kerb_line_d()},
                     {"height_m", options_.kerb_height_m}});
  }
  j["kerbs"] = kerbs;
  return j;
}

// ---------------------------------------------------------------------------------------------
// Chunk rasters.

std::unique_ptr<RoadScene::Chunk> RoadScene::BuildChunk(int64_t k) {
  std::lock_guard<std::mutex> build_lock(build_mutex_);
  if (!scratch_) scratch_ = std::make_unique<Scratch>();
  // Work on a raster with a margin so gradients and drawn lines at the chunk's edges come out
  // exactly as in the neighbouring chunk.
  constexpr int kMargin = 10;
  constexpr int kLineMargin = 64;
  const int rows = kChunkRows + 1 + 2 * kMargin;
  const int out_cols = 2 * half_cols_ + 1;
  const int cols = out_cols + 2 * kMargin;
  const int64_t row0 = k * kChunkRows - kMargin;  // global texel index of raster row 0
  const int64_t col0 = -half_cols_ - kMargin;
  const double texel = kTexelM;
  const double w = options_.road_half_width_m;
  const double kerb_line = -kerb_line_d();

  const LatticeField stone_fine(row0, col0, rows, cols, 2, seed_ ^ kStoneFine);
  const LatticeField stone_coarse(row0, col0, rows, cols, 5, seed_ ^ kStoneCoarse);
  const LatticeField tone_fine(row0, col0, rows, cols, 3, seed_ ^ kStoneToneFine);
  const LatticeField tone_coarse(row0, col0, rows, cols, 7, seed_ ^ kStoneToneCoarse);
  const LatticeField binder(row0, col0, rows, cols, 1, seed_ ^ kBinder);
  const LatticeField large(row0, col0, rows, cols, 150, seed_ ^ kLarge);
  const LatticeField very_large(row0, col0, rows, cols, 1000, seed_ ^ kVeryLarge);
  const LatticeField wear(row0, col0, rows, cols, 4, seed_ ^ kWear);
  const LatticeField large_wear(row0, col0, rows, cols, 12, seed_ ^ kWear ^ 1);
  const LatticeField rough(row0, col0, rows, cols, 6, seed_ ^ kRough);
  const LatticeField grass(row0, col0, rows, cols, 2, seed_ ^ kGrass);
  const LatticeField gravel(row0, col0, rows, cols, 4, seed_ ^ kGravel);

  cv::Mat& height = scratch_->height;
  cv::Mat& albedo = scratch_->albedo;
  cv::Mat& klass = scratch_->klass;
  // Geometry (what rays hit: potholes, cracks, patches) and relief (aggregate and grass
  // bumps of a few mm, far below stereo resolution): the relief only shades, so the rays see a
  // smooth surface and converge in one or two steps.
  cv::Mat& relief = scratch_->relief;
  relief.create(rows, cols, CV_32F);
  height.create(rows, cols, CV_32F);
  albedo.create(rows, cols, CV_32F);
  klass.create(rows, cols, CV_8U);

  // Per row: s, the kerb height there, and the patches/potholes overlapping the row.
  std::vector<double> row_s(rows), row_kerb(rows);
  for (int r = 0; r < rows; ++r) {
    row_s[r] = (row0 + r) * texel;
    row_kerb[r] = KerbHeightAt(row_s[r]);
  }
  const double s_lo = row_s.front() - 1.0;
  const double s_hi = row_s.back() + 1.0;

  const Textures* tex = textures_.get();
  // Photos are ~1.5 x 0.9 m; small cells leave room for random offsets inside a photo, so
  // tiles of the same photo show different parts of it.
  constexpr double kPhotoCellM = 0.36;
  constexpr double kPhotoBandM = 0.14;
  constexpr double kShoulderCellM = 0.9;

  // Photo texture lookup: tiles of random photo, orientation, flip, offset and brightness.
  auto photo_value = [&](const std::vector<cv::Mat>* photos, const cv::Mat* single, double s,
                         double d, double cell, double band, uint64_t field) {
    const int64_t i_lo = static_cast<int64_t>(std::floor((s - 0.5 * band) / cell));
    const int64_t j_lo = static_cast<int64_t>(std::floor((d - 0.5 * band) / cell));
    double sum = 0.0, weight_sum = 0.0;
    for (int64_t i = i_lo; i <= i_lo + 1; ++i) {
      const double wi = CellWeight(s, i, cell, band);
      if (wi <= 0.0) continue;
      for (int64_t j = j_lo; j <= j_lo + 1; ++j) {
        const double wj = CellWeight(d, j, cell, band);
        if (wj <= 0.0) continue;
        const uint64_t h = synth_internal::Hash3(i, j, seed_ ^ field);
        const cv::Mat& image =
            photos != nullptr ? (*photos)[h % photos->size()] : *single;
        // Quarter turns, a flip and a small extra rotation (+-5 deg); the offset keeps the
        // sampled square (cell plus blend band) inside the photo so no mirrored border shows.
        const double angle = (static_cast<int>((h >> 8) & 3) * 0.5 * kPi) +
                             (((h >> 10) & 1023) / 1023.0 - 0.5) * 0.17;
        const bool flip = ((h >> 20) & 1) != 0;
        const double brightness = 0.97 + 0.06 * (((h >> 21) & 1023) / 1023.0);
        const double radius = (0.5 * cell + 0.5 * band) * 1.09 / texel;
        const double u_span = std::max(0.0, image.cols - 1 - 2.0 * radius);
        const double v_span = std::max(0.0, image.rows - 1 - 2.0 * radius);
        const double u_off = std::min(radius, 0.5 * (image.cols - 1)) +
                             ((h >> 31) & 1023) / 1023.0 * u_span;
        const double v_off = std::min(radius, 0.5 * (image.rows - 1)) +
                             ((h >> 41) & 1023) / 1023.0 * v_span;
        const double ls = (s - (i + 0.5) * cell) / texel;
        double ld = (d - (j + 0.5) * cell) / texel;
        if (flip) ld = -ld;
        const double ca = std::cos(angle), sa = std::sin(angle);
        const double u = ca * ld - sa * ls + u_off;
        const double v = sa * ld + ca * ls + v_off;
        sum += wi * wj * brightness * SampleReflect(image, u, v);
        weight_sum += wi * wj;
      }
    }
    return weight_sum > 0.0 ? sum / weight_sum : 1.0;
  };

  cv::parallel_for_(cv::Range(0, rows), [&](const cv::Range& range) {
    for (int r = range.start; r < range.end; ++r) {
      const double s = row_s[r];
      const double kerb = row_kerb[r];
      float* h_row = height.ptr<float>(r);
      float* relief_row = relief.ptr<float>(r);
      float* a_row = albedo.ptr<float>(r);
      uint8_t* c_row = klass.ptr<uint8_t>(r);
      const double dash_phase = std::fmod(s, 9.0) < 0 ? std::fmod(s, 9.0) + 9.0 : std::fmod(s, 9.0);
      const bool dash_on = dash_phase < 3.0;
      for (int c = 0; c < cols; ++c) {
        const double d = (col0 + c) * texel;
        const double ad = std::abs(d);
        double a = 0.0, h = 0.0;
        SurfaceClass cls = SurfaceClass::kAsphalt;
        const bool kerb_side = d < 0.0 && kerb > 0.0;
        const double lowfreq =
            (1.0 + 0.24 * (large(r, c) - 0.5)) * (1.0 + 0.2 * (very_large(r, c) - 0.5));
        if (ad <= w + kGutterM || (kerb_side && ad <= kerb_line)) {
          // Asphalt: dark binder with aggregate stones of 5-25 mm.
          if (tex != nullptr) {
            a = 0.26 * photo_value(&tex->asphalt, nullptr, s, d, kPhotoCellM, kPhotoBandM,
                                   kPhotoCell);
            h = 0.0015 * (a / 0.26 - 1.0);
          } else {
            const double fine = stone_fine(r, c);
            const double coarse = stone_coarse(r, c);
            const double m_fine = SmoothStep(0.58, 0.66, fine);
            const double m_coarse = SmoothStep(0.60, 0.68, 0.8 * coarse + 0.2 * fine);
            const double stone = std::max(m_fine, m_coarse);
            const double tone = m_coarse > m_fine ? 0.30 + 0.30 * tone_coarse(r, c)
                                                  : 0.26 + 0.28 * tone_fine(r, c);
            const double matrix = 0.11 + 0.07 * binder(r, c);
            a = matrix + (tone - matrix) * stone;
            h = 0.002 * stone + 0.0004 * binder(r, c);
          }
          a *= lowfreq;
          if (options_.lane_markings) {
            // Dashed centre line (3 m on, 6 m off) and solid edge lines, worn in places.
            const double edge_d = w - 0.2;
            double paint = 0.0;
            if (dash_on) paint = std::max(paint, SmoothStep(0.065, 0.055, ad));
            paint = std::max(paint, SmoothStep(0.08, 0.07, std::abs(ad - edge_d)));
            if (paint > 0.0) {
              const double worn =
                  SmoothStep(0.2, 0.34, 0.6 * wear(r, c) + 0.4 * large_wear(r, c));
              paint *= worn;
              a = a + (0.72 * (0.9 + 0.2 * binder(r, c)) - a) * paint;
              h += 0.001 * paint;
              if (paint > 0.5) cls = SurfaceClass::kMarking;
            }
          }
        } else if (kerb_side) {
          const double behind = ad - kerb_line;
          cls = SurfaceClass::kKerb;
          if (behind < kKerbStoneM) {
            a = 0.48 + 0.08 * (tone_fine(r, c) - 0.5) + 0.05 * (binder(r, c) - 0.5);
          } else if (behind < kKerbStoneM + kVergeM) {
            if (tex != nullptr && !tex->brick.empty()) {
              a = 0.34 * photo_value(nullptr, &tex->brick, s, d, kShoulderCellM, 0.15,
                                     kShoulderCell);
            } else {
              // Concrete pavers 0.4 x 0.2 m with dark joints.
              const double u = (behind - kKerbStoneM) / 0.2;
              const double v = s / 0.4 + 0.5 * (static_cast<int64_t>(std::floor(u)) & 1);
              const double fu = u - std::floor(u), fv = v - std::floor(v);
              const double joint = std::min(SmoothStep(0.0, 0.04, std::min(fu, 1.0 - fu)),
                                            SmoothStep(0.0, 0.02, std::min(fv, 1.0 - fv)));
              const double paver = 0.36 + 0.1 * HashUnit(static_cast<int64_t>(std::floor(u)),
                                                          static_cast<int64_t>(std::floor(v)),
                                                          seed_ ^ 99);
              a = (0.15 + (paver - 0.15) * joint) * (0.9 + 0.2 * stone_fine(r, c));
            }
          } else {
            cls = SurfaceClass::kShoulder;
            a = tex != nullptr && !tex->grass.empty()
                    ? 0.22 * photo_value(nullptr, &tex->grass, s, d, kShoulderCellM, 0.2,
                                         kShoulderCell)
                    : 0.10 + 0.22 * grass(r, c) * (0.6 + 0.8 * rough(r, c));
          }
          a *= lowfreq;
          h = 0.001 * (a - 0.3);
        } else {
          cls = SurfaceClass::kShoulder;
          const double beyond = ad - w - kGutterM;
          if (beyond < kGravelM) {
            a = tex != nullptr && !tex->gravel.empty()
                    ? 0.3 * photo_value(nullptr, &tex->gravel, s, d, kShoulderCellM, 0.2,
                                        kShoulderCell)
                    : 0.18 + 0.3 * SmoothStep(0.45, 0.6, gravel(r, c)) *
                                 (0.5 + 0.5 * tone_coarse(r, c)) + 0.05 * binder(r, c);
            h = 0.004 * (gravel(r, c) - 0.5);
          } else {
            a = tex != nullptr && !tex->grass.empty()
                    ? 0.22 * photo_value(nullptr, &tex->grass, s, d, kShoulderCellM, 0.2,
                                         kShoulderCell)
                    : 0.10 + 0.22 * grass(r, c) * (0.6 + 0.8 * rough(r, c));
            h = 0.01 * (rough(r, c) - 0.5) + 0.003 * (grass(r, c) - 0.5);
          }
          a *= lowfreq;
        }
        h_row[c] = 0.0f;
        relief_row[c] = static_cast<float>(h);
        a_row[c] = static_cast<float>(a);
        c_row[c] = static_cast<uint8_t>(cls);
      }
    }
  });

  // Patches: rectangles of another asphalt, slightly proud of the surface, sealed edges.
  for (const Patch& p : patches_) {
    if (p.s_max_m < s_lo || p.s_min_m > s_hi) continue;
    for (int r = 0; r < rows; ++r) {
      const double s = row_s[r];
      if (s < p.s_min_m - 0.02 || s > p.s_max_m + 0.02) continue;
      const int c_lo = std::max(0, static_cast<int>(std::floor(p.d_min_m / texel - col0)) - 5);
      const int c_hi = std::min(cols - 1, static_cast<int>(std::ceil(p.d_max_m / texel - col0)) + 5);
      for (int c = c_lo; c <= c_hi; ++c) {
        const double d = (col0 + c) * texel;
        const double inside = std::min(std::min(s - p.s_min_m, p.s_max_m - s),
                                       std::min(d - p.d_min_m, p.d_max_m - d));
        if (inside < -0.012) continue;
        float& a = albedo.at<float>(r, c);
        if (inside < 0.0) {
          a *= 0.55f;  // the bitumen seal along the patch edge
          continue;
        }
        // A finer, more uniform mix than the old surface, in the patch's own tone.
        const double fine = stone_fine(r, c);
        const double stone = SmoothStep(0.55, 0.63, 0.6 * fine + 0.4 * tone_coarse(r, c));
        const double base = 0.11 * p.tone * (0.8 + 0.4 * binder(r, c));
        const double chip = (0.26 + 0.22 * tone_fine(r, c)) * p.tone;
        a = static_cast<float>(base + (chip - base) * stone) *
            static_cast<float>(1.0 + 0.24 * (large(r, c) - 0.5));
        height.at<float>(r, c) = static_cast<float>(0.003 + 0.001 * stone);
        klass.at<uint8_t>(r, c) = static_cast<uint8_t>(SurfaceClass::kPatch);
      }
    }
  }

  // Potholes: elliptical depressions with steep crumbled walls and a rough, darker floor.
  for (const Pothole& p : potholes_) {
    const double reach = p.semi_axis_a_m * 1.15;
    if (p.s_m + reach < s_lo || p.s_m - reach > s_hi) continue;
    const double ca = std::cos(p.orientation_rad), sa = std::sin(p.orientation_rad);
    const int r_lo = std::max(0, static_cast<int>(std::floor((p.s_m - reach) / texel - row0)));
    const int r_hi = std::min(rows - 1, static_cast<int>(std::ceil((p.s_m + reach) / texel - row0)));
    const int c_lo = std::max(0, static_cast<int>(std::floor((p.d_m - reach) / texel - col0)));
    const int c_hi = std::min(cols - 1, static_cast<int>(std::ceil((p.d_m + reach) / texel - col0)));
    for (int r = r_lo; r <= r_hi; ++r) {
      const double ds = row_s[r] - p.s_m;
      for (int c = c_lo; c <= c_hi; ++c) {
        const double dd = (col0 + c) * texel - p.d_m;
        const double u = (ca * ds + sa * dd) / p.semi_axis_a_m;
        const double v = (-sa * ds + ca * dd) / p.semi_axis_b_m;
        // Irregular rim: the radius is modulated by noise.
        const double rho = std::sqrt(u * u + v * v) * (1.0 + 0.12 * (rough(r, c) - 0.5));
        if (rho > 1.12) continue;
        const double floor_depth = p.depth_m * (1.0 - SmoothStep(0.72, 1.0, rho));
        const double floor_rough = p.depth_m * 0.2 * (gravel(r, c) - 0.5) *
                                   (1.0 - SmoothStep(0.6, 0.95, rho));
        height.at<float>(r, c) += static_cast<float>(-floor_depth + floor_rough);
        float& a = albedo.at<float>(r, c);
        if (rho < 1.0) {
          const double inner = 1.0 - SmoothStep(0.7, 1.0, rho);
          const double grit = 0.12 + 0.2 * SmoothStep(0.4, 0.7, gravel(r, c));
          a = static_cast<float>(a * (1.0 - 0.7 * inner) + grit * 0.85 * inner);
          klass.at<uint8_t>(r, c) = static_cast<uint8_t>(SurfaceClass::kPothole);
        } else {
          a *= static_cast<float>(0.75 + 0.25 * SmoothStep(1.0, 1.12, rho));
        }
      }
    }
  }

  // Cast shadows inside potholes: march from each texel of a pothole towards the sun over the
  // geometry raster; a texel that the rim hides gets ambient light only.
  cv::Mat& shadow = scratch_->shadow;
  shadow.create(rows, cols, CV_8U);
  shadow.setTo(0);
  {
    const double tan_elevation = sun_direction_enu_.z() / sun_direction_enu_.head<2>().norm();
    for (const Pothole& p : potholes_) {
      const double reach = p.semi_axis_a_m * 1.15;
      if (p.s_m + reach < s_lo || p.s_m - reach > s_hi) continue;
      const Eigen::Vector2d centre = EnuFromRoadCoordinates(p.s_m, 0.0);
      const double heading = HeadingAt(Coordinates(centre.x(), centre.y()).foot_x);
      const Eigen::Vector2d e_s(std::cos(heading), std::sin(heading));
      const Eigen::Vector2d e_d(-std::sin(heading), std::cos(heading));
      const Eigen::Vector2d sun = sun_direction_enu_.head<2>().normalized();
      const double step_r = sun.dot(e_s), step_c = sun.dot(e_d);  // texels per step
      const double rise = texel * tan_elevation;                  // metres per step
      const int max_steps = static_cast<int>(std::ceil(p.depth_m * 1.3 / rise)) + 1;
      const int r_lo = std::max(0, static_cast<int>(std::floor((p.s_m - reach) / texel - row0)));
      const int r_hi = std::min(rows - 1, static_cast<int>(std::ceil((p.s_m + reach) / texel - row0)));
      const int c_lo = std::max(0, static_cast<int>(std::floor((p.d_m - reach) / texel - col0)));
      const int c_hi = std::min(cols - 1, static_cast<int>(std::ceil((p.d_m + reach) / texel - col0)));
      for (int r = r_lo; r <= r_hi; ++r) {
        for (int c = c_lo; c <= c_hi; ++c) {
          const float h0 = height.at<float>(r, c);
          if (h0 > -0.002f) continue;  // only the depression itself can be shadowed
          for (int k = 1; k <= max_steps; ++k) {
            const int rr = static_cast<int>(std::lround(r + k * step_r));
            const int cc = static_cast<int>(std::lround(c + k * step_c));
            if (rr < 0 || rr >= rows || cc < 0 || cc >= cols) break;
            if (height.at<float>(rr, cc) > h0 + k * rise) {
              shadow.at<uint8_t>(r, c) = 1;
              break;
            }
          }
        }
      }
    }
  }

  // Cracks: anti-aliased polylines drawn into a coverage mask with a wide margin (line
  // clipping then happens far from the part we keep).
  {
    const int mask_rows = rows + 2 * kLineMargin;
    const int mask_cols = cols + 2 * kLineMargin;
    cv::Mat& mask = scratch_->mask;
    bool mask_clear = false;
    constexpr int kShift = 4;
    for (const Crack& crack : cracks_) {
      bool near = false;
      for (const Eigen::Vector2d& p : crack.polyline_sd) {
        if (p.x() > s_lo - 0.5 && p.x() < s_hi + 0.5) {
          near = true;
          break;
        }
      }
      if (!near) continue;
      if (!mask_clear) {
        mask.create(mask_rows, mask_cols, CV_8U);
        mask.setTo(0);
        mask_clear = true;
      }
      std::vector<cv::Point> points;
      for (const Eigen::Vector2d& p : crack.polyline_sd) {
        const double x = (p.y() / texel - col0 + kLineMargin) * (1 << kShift);
        const double y = (p.x() / texel - row0 + kLineMargin) * (1 << kShift);
        points.emplace_back(static_cast<int>(std::lround(x)), static_cast<int>(std::lround(y)));
      }
      const double width_px = crack.width_m / texel;
      const int thickness = std::max(1, static_cast<int>(std::lround(width_px)));
      // Coverage below one texel is encoded in the intensity (depth and darkness scale).
      const int value = static_cast<int>(std::lround(std::min(1.0, width_px) * 200.0 +
                                                     crack.depth_m * 5500.0));
      cv::polylines(mask, std::vector<std::vector<cv::Point>>{points}, false,
                    cv::Scalar(std::min(255, value)), thickness, cv::LINE_AA, kShift);
    }
    if (mask_clear) {
      for (int r = 0; r < rows; ++r) {
        const uint8_t* m_row = mask.ptr<uint8_t>(r + kLineMargin) + kLineMargin;
        float* h_row = height.ptr<float>(r);
        float* a_row = albedo.ptr<float>(r);
        uint8_t* c_row = klass.ptr<uint8_t>(r);
        for (int c = 0; c < cols; ++c) {
          if (m_row[c] == 0) continue;
          const double m = m_row[c] / 255.0;
          h_row[c] -= static_cast<float>(0.01 * m);
          a_row[c] *= static_cast<float>(1.0 - 0.8 * std::min(1.0, 1.3 * m));
          if (m > 0.35 && c_row[c] != static_cast<uint8_t>(SurfaceClass::kPothole)) {
            c_row[c] = static_cast<uint8_t>(SurfaceClass::kCrack);
          }
        }
      }
    }
  }

  // Shading: the normal of base surface (without the kerb step, whose face is rendered apart)
  // plus detail, from central differences; light from the sun plus ambient.
  cv::Mat& shaded = scratch_->shaded;
  shaded.create(rows, cols, CV_32F);
  cv::parallel_for_(cv::Range(1, rows - 1), [&](const cv::Range& range) {
    for (int r = range.start; r < range.end; ++r) {
      const double s = row_s[r];
      // The profile gradient along s and the heading are taken at the centreline: across the
      // road they change by curvature terms far below what shading can show.
      const Eigen::Vector2d centre = EnuFromRoadCoordinates(s, 0.0);
      const RoadCoordinates rc0 = Coordinates(centre.x(), centre.y());
      const double heading = HeadingAt(rc0.foot_x);
      const double slope = CentrelineSlope(rc0.foot_x);
      const double grade_s = ProfileSlope(rc0.foot_x) / std::sqrt(1.0 + slope * slope);
      const double ch = std::cos(heading), sh = std::sin(heading);
      const float* h_prev = height.ptr<float>(r - 1);
      const float* h_next = height.ptr<float>(r + 1);
      const float* h_row = height.ptr<float>(r);
      const float* q_prev = relief.ptr<float>(r - 1);
      const float* q_next = relief.ptr<float>(r + 1);
      const float* q_row = relief.ptr<float>(r);
      const float* a_row = albedo.ptr<float>(r);
      float* out = shaded.ptr<float>(r);
      const uint8_t* shadow_row = shadow.ptr<uint8_t>(r);
      for (int c = 1; c < cols - 1; ++c) {
        const double d = (col0 + c) * texel;
        // Keep one side of the kerb for both samples so the step does not enter the slope.
        const int side = d < -kerb_line ? 1 : -1;
        const double b_minus = CrossHeight(d - texel, row_kerb[r], side);
        const double b_plus = CrossHeight(d + texel, row_kerb[r], side);
        const double dz_dd = (b_plus + h_row[c + 1] + q_row[c + 1] - b_minus - h_row[c - 1] -
                              q_row[c - 1]) / (2.0 * texel);
        const double dz_ds =
            grade_s + (h_next[c] + q_next[c] - h_prev[c] - q_prev[c]) / (2.0 * texel);
        // Normal in (s, d, up), then to ENU.
        Eigen::Vector3d n_sd(-dz_ds, -dz_dd, 1.0);
        n_sd.normalize();
        const Eigen::Vector3d n_enu(n_sd.x() * ch - n_sd.y() * sh, n_sd.x() * sh + n_sd.y() * ch,
                                    n_sd.z());
        out[c] = static_cast<float>(
            a_row[c] * (shadow_row[c] != 0 ? options_.ambient : Shading(n_enu)));
      }
    }
  });
  // Anti-aliasing for point-sampled rays (see texture_prefilter_m).
  const double sigma = std::min(options_.texture_prefilter_m / texel, (kMargin - 2) / 3.0);
  if (sigma > 0.05) {
    cv::Mat inner = shaded(cv::Rect(1, 1, cols - 2, rows - 2));
    cv::GaussianBlur(inner, inner, cv::Size(0, 0), sigma, sigma,
                     cv::BORDER_REPLICATE | cv::BORDER_ISOLATED);
  }
  std::unique_ptr<Chunk> chunk;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (!spare_chunks_.empty()) {
      chunk = std::move(spare_chunks_.back());
      spare_chunks_.pop_back();
    }
  }
  if (!chunk) chunk = std::make_unique<Chunk>();
  chunk->index = k;
  chunk->half_cols = half_cols_;
  chunk->cols = out_cols;
  const size_t n = static_cast<size_t>(kChunkRows + 1) * out_cols;
  chunk->height.resize(n);
  chunk->radiance.resize(n);
  chunk->surface_class.resize(n);
  for (int r = 0; r < kChunkRows + 1; ++r) {
    const size_t o = static_cast<size_t>(r) * out_cols;
    std::copy_n(height.ptr<float>(r + kMargin) + kMargin, out_cols, chunk->height.data() + o);
    std::copy_n(shaded.ptr<float>(r + kMargin) + kMargin, out_cols, chunk->radiance.data() + o);
    std::copy_n(klass.ptr<uint8_t>(r + kMargin) + kMargin, out_cols,
                chunk->surface_class.data() + o);
  }
  return chunk;
}

double RoadScene::Shading(const Eigen::Vector3d& normal_in_enu) const {
  const double ambient = options_.ambient;
  const double lambert = std::max(0.0, normal_in_enu.dot(sun_direction_enu_));
  return (ambient + (1.0 - ambient) * lambert / sun_direction_enu_.z());
}

const RoadScene::Chunk* RoadScene::GetChunk(int64_t k) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    auto it = chunks_.find(k);
    if (it != chunks_.end()) return it->second.get();
  }
  std::unique_ptr<Chunk> built = BuildChunk(k);
  std::lock_guard<std::mutex> lock(mutex_);
  auto it = chunks_.find(k);
  if (it != chunks_.end()) return it->second.get();  // another thread was faster: same data
  const Chunk* result = built.get();
  chunks_.emplace(k, std::move(built));
  return result;
}

void RoadScene::Prefetch(int64_t k_min, int64_t k_max) {
  // Chunks are built one after another; each build is parallel inside.
  for (int64_t k = k_min; k <= k_max; ++k) GetChunk(k);
}

void RoadScene::EvictOutside(int64_t k_min, int64_t k_max) {
  std::lock_guard<std::mutex> lock(mutex_);
  for (auto it = chunks_.begin(); it != chunks_.end();) {
    if (it->first < k_min || it->first > k_max) {
      if (spare_chunks_.size() < 2) spare_chunks_.push_back(std::move(it->second));
      it = chunks_.erase(it);
    } else {
      ++it;
    }
  }
}

namespace {

struct TexelPosition {
  int row, col;
  float fr, fc;
};

inline TexelPosition Locate(const RoadScene::Chunk& chunk, double s, double d) {
  const double fr = s / RoadScene::kTexelM - static_cast<double>(chunk.index) * RoadScene::kChunkRows;
  double fc = d / RoadScene::kTexelM + chunk.half_cols;
  fc = std::clamp(fc, 0.0, static_cast<double>(chunk.cols - 1) - 1e-6);
  TexelPosition p;
  int row = static_cast<int>(fr);
  row -= (fr < row) ? 1 : 0;
  p.row = std::clamp(row, 0, RoadScene::kChunkRows - 1);
  p.col = static_cast<int>(fc);
  p.fr = static_cast<float>(std::clamp(fr - p.row, 0.0, 1.0));
  p.fc = static_cast<float>(fc - p.col);
  return p;
}

inline double Bilinear(const std::vector<float>& raster, int cols, const TexelPosition& p) {
  const float* r0 = &raster[static_cast<size_t>(p.row) * cols + p.col];
  const float* r1 = r0 + cols;
  const float top = r0[0] + (r0[1] - r0[0]) * p.fc;
  const float bottom = r1[0] + (r1[1] - r1[0]) * p.fc;
  return top + (bottom - top) * p.fr;
}

}  // namespace

double RoadScene::DetailHeight(const Chunk& chunk, double s, double d) {
  return Bilinear(chunk.height, chunk.cols, Locate(chunk, s, d));
}

double RoadScene::DetailRadiance(const Chunk& chunk, double s, double d) {
  return Bilinear(chunk.radiance, chunk.cols, Locate(chunk, s, d));
}

SurfaceClass RoadScene::DetailClass(const Chunk& chunk, double s, double d) {
  const TexelPosition p = Locate(chunk, s, d);
  const int row = p.row + (p.fr >= 0.5f ? 1 : 0);
  const int col = std::min(p.col + (p.fc >= 0.5f ? 1 : 0), chunk.cols - 1);
  return static_cast<SurfaceClass>(chunk.surface_class[static_cast<size_t>(row) * chunk.cols + col]);
}

double RoadScene::Height(double x, double y) {
  const RoadCoordinates rc = Coordinates(x, y);
  const Chunk* chunk = GetChunk(ChunkIndexOf(rc.s));
  return BaseHeight(rc) + DetailHeight(*chunk, rc.s, rc.d);
}

SurfaceClass RoadScene::ClassAt(double x, double y) {
  const RoadCoordinates rc = Coordinates(x, y);
  const Chunk* chunk = GetChunk(ChunkIndexOf(rc.s));
  return DetailClass(*chunk, rc.s, rc.d);
}

RoadScene::View::View(RoadScene* scene, int64_t k_min, int64_t k_max)
    : scene_(scene), k_min_(k_min) {
  scene->Prefetch(k_min, k_max);
  for (int64_t k = k_min; k <= k_max; ++k) chunks_.push_back(scene->GetChunk(k));
}

double RoadScene::View::Height(const RoadCoordinates& rc, int kerb_side) const {
  const Chunk* chunk = ChunkFor(rc.s);
  const double detail = chunk != nullptr ? DetailHeight(*chunk, rc.s, rc.d) : 0.0;
  return scene_->BaseHeight(rc, kerb_side) + detail;
}

}  // namespace pavemap
