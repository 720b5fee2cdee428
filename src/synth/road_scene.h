#pragma once

// The synthetic road world: a heightfield z = h(x, y) in ENU metres with an albedo and a damage
// class at every point. The road follows a smooth curved centreline; its geometry (grade,
// camber, shoulders, a kerb step) is analytic, and the fine detail (asphalt aggregate,
// potholes, cracks, patches, lane markings) lives in rasters of road coordinates that are
// generated on demand in 2 m chunks. Everything is a pure function of the seed, so chunks can
// be built in any order and every query gives the same answer.

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <nlohmann/json_fwd.hpp>
#include <string>
#include <vector>

namespace pavemap {

// Per-point class of the true surface (surface.ply, damage.json).
enum class SurfaceClass : uint8_t {
  kAsphalt = 0,
  kPothole = 1,
  kCrack = 2,
  kPatch = 3,
  kMarking = 4,
  kShoulder = 5,   // gravel or grass beside the road
  kKerb = 6,       // kerb stone and the raised verge behind it
};
const char* ToString(SurfaceClass surface_class);

struct RoadSceneOptions {
  // Half of the carriageway width (m); the road is 7 m wide.
  double road_half_width_m = 3.5;
  // Cross slope of the crowned carriageway (camber), fraction.
  double cross_slope = 0.02;
  // Mean longitudinal grade, fraction.
  double grade = 0.015;
  // Scale of the vertical curve on top of the grade (a sine of random amplitude 0.3–0.8 m and
  // wavelength 150–300 m): 1 = as drawn, 0 = none (with cross_slope 0 the road is a plane).
  // The random draws do not depend on it, so the rest of the world stays the same.
  double vertical_profile_scale = 1.0;
  // Minimum curvature radius of the centreline (m); amplitudes are scaled to respect it.
  double min_curve_radius_m = 60.0;
  // Kerb step height (m) and fraction of the road length (right-hand side) that has a kerb.
  double kerb_height_m = 0.12;
  double kerb_fraction = 0.5;
  // Damage density: potholes and crack systems per 100 m of road, patches per 100 m.
  double potholes_per_100m = 6.0;
  double cracks_per_100m = 10.0;
  double patches_per_100m = 3.0;
  // Lane markings (dashed centre line, solid edge lines).
  bool lane_markings = true;
  // Directory with asphalt/*.jpg and shoulder/{grass,gravel,brick}.png photographs; empty:
  // procedural textures.
  std::string texture_dir;
  // Anti-aliasing of the texture for point-sampled rays: Gaussian sigma (m) applied to the
  // radiance rasters, about half a pixel's footprint on the ground (a real pixel integrates
  // over its footprint). < 0: SynthWorld sets it from the flight height and focal length.
  double texture_prefilter_m = -1.0;
  // Half-width (m) of the textured rasters across the road; < 0: SynthWorld sets it from the
  // camera footprint (up to 14 m). Beyond it the outermost texels repeat.
  double raster_half_width_m = -1.0;
  // Sun elevation (deg) and the share of light that is ambient (Lambertian shading).
  double sun_elevation_deg = 50.0;
  double ambient = 0.35;

  void Check() const;
};
nlohmann::ordered_json RoadSceneOptionsToJson(const RoadSceneOptions& options);
void RoadSceneOptionsFromJson(const nlohmann::json& json, const std::string& context,
                              RoadSceneOptions* options);

struct Pothole {
  int id = 0;
  double s_m = 0.0, d_m = 0.0;        // centre in road coordinates
  double semi_axis_a_m = 0.0;         // along `orientation`
  double semi_axis_b_m = 0.0;
  double orientation_rad = 0.0;       // of axis a, from the road direction
  double depth_m = 0.0;
};

struct Crack {
  int id = 0;
  double width_m = 0.0;
  double depth_m = 0.0;
  std::vector<Eigen::Vector2d> polyline_sd;  // road coordinates (s, d)
};

struct Patch {
  int id = 0;
  double s_min_m = 0.0, s_max_m = 0.0, d_min_m = 0.0, d_max_m = 0.0;
  double tone = 1.0;  // albedo factor of the patch material
};

// A segment of the right-hand kerb (d = -kerb offset), with 1.5 m ramps at both ends.
struct KerbSegment {
  double s_begin_m = 0.0;
  double s_end_m = 0.0;
};

// Road coordinates of a point: s along the centreline (arc length, m), d to the left of it.
struct RoadCoordinates {
  double s = 0.0;
  double d = 0.0;
  double foot_x = 0.0;  // centreline parameter of the foot point (road-frame x)
};

class RoadScene {
 public:
  // Damage, kerbs and markings are laid out along s in [s_min_m, s_max_m].
  RoadScene(const RoadSceneOptions& options, uint64_t seed, double s_min_m, double s_max_m);
  ~RoadScene();
  RoadScene(const RoadScene&) = delete;
  RoadScene& operator=(const RoadScene&) = delete;

  const RoadSceneOptions& options() const { return options_; }
  uint64_t seed() const { return seed_; }

  // --- centreline (analytic; road frame = ENU rotated by road_yaw about the origin) ---
  // Centreline lateral offset F(x) in the road frame and its derivatives.
  double CentrelineY(double x_road) const;
  double CentrelineSlope(double x_road) const;
  double CentrelineCurvatureTerm(double x_road) const;  // F''(x)
  // Vertical profile of the road along the centreline parameter.
  double ProfileZ(double x_road) const;
  double ProfileSlope(double x_road) const;
  double ProfileSecond(double x_road) const;
  double road_yaw_rad() const { return road_yaw_rad_; }
  Eigen::Vector2d RoadFromEnu(double x, double y) const;
  Eigen::Vector2d EnuFromRoad(double x_road, double y_road) const;
  // ENU heading of the centreline at road-frame x.
  double HeadingAt(double x_road) const;
  // ENU position of the road point (s, d) on the base surface; inverse of Coordinates up to
  // the approximation of the foot point (sub-mm).
  Eigen::Vector2d EnuFromRoadCoordinates(double s, double d) const;

  RoadCoordinates Coordinates(double x, double y) const;

  // --- heights ---
  // Analytic base surface (profile, camber, shoulders, kerb) at road coordinates. `raised`
  // selects the side of the kerb discontinuity: +1 the verge side, -1 the road side, 0 by d.
  double BaseHeight(const RoadCoordinates& rc, int kerb_side = 0) const;
  // The cross profile alone (camber, shoulders, kerb step of the given height) at offset d.
  double CrossHeight(double d, double kerb_height, int kerb_side = 0) const;
  // Kerb step height at s (0 where there is no kerb), and the d of the kerb line.
  double KerbHeightAt(double s) const;
  double kerb_line_d() const { return -(options_.road_half_width_m + 0.15); }
  bool HasKerbBetween(double s_a, double s_b) const;

  // The true surface height at an ENU point (base + detail). Builds chunks as needed; thread
  // safe. Hot loops use a View over prefetched chunks instead.
  double Height(double x, double y);
  SurfaceClass ClassAt(double x, double y);

  // --- fine detail rasters ---
  static constexpr double kTexelM = 0.004;
  static constexpr int kChunkRows = 500;  // texels along s per chunk (2 m)
  struct Chunk {
    int64_t index = 0;
    int half_cols = 0;  // the raster spans d in [-half_cols, half_cols] * kTexelM
    int cols = 0;       // 2 * half_cols + 1
    // (kChunkRows + 1) x cols, row r at s = (index * kChunkRows + r) * kTexelM, column c at
    // d = (c - half_cols) * kTexelM. Beyond the raster the outermost column is repeated.
    std::vector<float> height;     // detail height (m) added to the base surface
    std::vector<float> radiance;   // albedo x Lambertian shading (flat ground: albedo)
    std::vector<uint8_t> surface_class;
  };
  // The chunk covering chunk index `k`, building it if needed (thread safe; the pointer stays
  // valid until the next EvictOutside call).
  const Chunk* GetChunk(int64_t k);
  static int64_t ChunkIndexOf(double s) {
    const double f = s * (1.0 / (kTexelM * kChunkRows));
    const int64_t k = static_cast<int64_t>(f);
    return k - ((f < static_cast<double>(k)) ? 1 : 0);
  }
  // Frees chunks outside [k_min, k_max] (call between frames, never while rendering).
  void EvictOutside(int64_t k_min, int64_t k_max);
  // Builds all chunks of [k_min, k_max] (in parallel) that are not cached yet.
  void Prefetch(int64_t k_min, int64_t k_max);

  // Height and radiance of the detail rasters at (s, d): bilinear. `chunk` must be the one
  // covering s.
  static double DetailHeight(const Chunk& chunk, double s, double d);
  static double DetailRadiance(const Chunk& chunk, double s, double d);
  static SurfaceClass DetailClass(const Chunk& chunk, double s, double d);

  // Read-only access to a prefetched range of chunks, for the renderer's inner loops.
  class View {
   public:
    View(RoadScene* scene, int64_t k_min, int64_t k_max);
    const RoadScene& scene() const { return *scene_; }
    // nullptr when s is outside the prefetched range.
    const Chunk* ChunkFor(double s) const {
      const int64_t k = ChunkIndexOf(s);
      if (k < k_min_ || k >= k_min_ + static_cast<int64_t>(chunks_.size())) return nullptr;
      return chunks_[static_cast<size_t>(k - k_min_)];
    }
    // Base + detail height at road coordinates (kerb side as in BaseHeight).
    double Height(const RoadCoordinates& rc, int kerb_side = 0) const;

   private:
    RoadScene* scene_;
    int64_t k_min_;
    std::vector<const Chunk*> chunks_;
  };

  // Half-width (m) of the detail rasters across the road.
  double raster_half_width_m() const { return half_cols_ * kTexelM; }

  // Lambertian shading factor of a surface normal (ENU), 1 for flat ground.
  double Shading(const Eigen::Vector3d& normal_in_enu) const;
  const Eigen::Vector3d& sun_direction_enu() const { return sun_direction_enu_; }
  // Albedo of the kerb's vertical face.
  double KerbFaceAlbedo() const { return 0.42; }

  const std::vector<Pothole>& potholes() const { return potholes_; }
  const std::vector<Crack>& cracks() const { return cracks_; }
  const std::vector<Patch>& patches() const { return patches_; }
  const std::vector<KerbSegment>& kerbs() const { return kerbs_; }

  // damage.json contents for damage whose centre lies within [s_min, s_max].
  nlohmann::ordered_json DamageToJson(double s_min, double s_max) const;

 private:
  struct Textures;
  std::unique_ptr<Chunk> BuildChunk(int64_t k);
  void LayOutDamage(double s_min_m, double s_max_m);
  void BuildArcLengthTable(double x_min, double x_max);
  double ArcLength(double x_road) const;

  RoadSceneOptions options_;
  uint64_t seed_;
  int half_cols_ = 0;
  // Scratch rasters of BuildChunk, reused so that building does not page-fault fresh memory.
  struct Scratch;
  std::unique_ptr<Scratch> scratch_;
  mutable std::mutex build_mutex_;
  std::vector<std::unique_ptr<Chunk>> spare_chunks_;
  double road_yaw_rad_ = 0.0, road_cos_ = 1.0, road_sin_ = 0.0;
  // F(x) = sum a_i sin(k_i x + p_i) - F(0): lateral; G(x) = grade x + b sin(q x + r): vertical.
  std::array<double, 2> lateral_amplitude_{}, lateral_wavenumber_{}, lateral_phase_{};
  double lateral_offset_ = 0.0;
  double vertical_amplitude_ = 0.0, vertical_wavenumber_ = 0.0, vertical_phase_ = 0.0;
  double vertical_offset_ = 0.0;
  // Tables over road-frame x (linear interpolation; errors of a few micrometres): the arc
  // length, the centreline offset F and slope F', the vertical profile G. The hot per-pixel
  // queries use them instead of evaluating sines.
  struct TableNode {
    double y, slope, s, z;  // F(x), F'(x), arc length s(x), profile G(x)
  };
  double table_x0_ = 0.0, table_dx_ = 0.05, table_inv_dx_ = 20.0;
  std::vector<TableNode> table_;
  // Index and fraction of x in the table (clamped to its ends).
  void TableIndex(double x, int* i, double* t) const {
    const double f = (x - table_x0_) * table_inv_dx_;
    int k = static_cast<int>(f);
    k -= (f < k) ? 1 : 0;  // floor without a libm call
    const int last = static_cast<int>(table_.size()) - 2;
    k = k < 0 ? 0 : (k > last ? last : k);
    *i = k;
    *t = f - k;
  }
  Eigen::Vector3d sun_direction_enu_;

  std::vector<Pothole> potholes_;
  std::vector<Crack> cracks_;
  std::vector<Patch> patches_;
  std::vector<KerbSegment> kerbs_;
  std::unique_ptr<Textures> textures_;

  std::mutex mutex_;
  std::map<int64_t, std::unique_ptr<Chunk>> chunks_;
};

}  // namespace pavemap
