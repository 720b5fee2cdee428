#include "synth/synth.h"

#include <glog/logging.h>

#include <algorithm>
#include <array>
#include <bitset>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <ostream>
#include <stdexcept>

#include "core/error.h"
#include "core/json_fields.h"
#include "core/progress.h"
#include "core/timer.h"
#include "io/atomic_write.h"
#include "io/calibration.h"
#include "io/json_file.h"
#include "io/trajectory_io.h"

namespace pavemap {
namespace {

// Writes an image through AtomicFile (the temporary keeps the .png extension).
void WritePng(const std::string& path, const cv::Mat& image) {
  AtomicFile file(path);
  // Level 1: the noise of real sensors makes PNG compress poorly at any level, and level 1
  // is several times faster than the default.
  if (!cv::imwrite(file.temp_path(), image, {cv::IMWRITE_PNG_COMPRESSION, 1})) {
    throw std::runtime_error("cannot write " + path);
  }
  file.Commit();
}

std::string FrameName(int i) {
  char name[32];
  std::snprintf(name, sizeof(name), "%06d.png", i);
  return name;
}

// The true surface sampled on an ENU grid, for the cells some left image saw. Tiles of
// 64 x 64 cells, kept in a std::map so the output order is sorted and deterministic.
class SurfaceGrid {
 public:
  explicit SurfaceGrid(double spacing) : spacing_(spacing) {}

  // Marks the cell of an ENU point as seen; returns true when it is new.
  bool Mark(double x, double y, int64_t* i_out, int64_t* j_out) {
    const int64_t i = static_cast<int64_t>(std::floor(x / spacing_ + 0.5));
    const int64_t j = static_cast<int64_t>(std::floor(y / spacing_ + 0.5));
    Tile& tile = tiles_[{FloorDiv64(i), FloorDiv64(j)}];
    const int index = static_cast<int>((i & 63) * 64 + (j & 63));
    *i_out = i;
    *j_out = j;
    if (tile.seen[index]) return false;
    tile.seen[index] = true;
    return true;
  }
  void Set(int64_t i, int64_t j, float z, uint8_t cls) {
    Tile& tile = tiles_[{FloorDiv64(i), FloorDiv64(j)}];
    const int index = static_cast<int>((i & 63) * 64 + (j & 63));
    tile.z[index] = z;
    tile.cls[index] = cls;
  }
  double spacing() const { return spacing_; }
  long size() const {
    long n = 0;
    for (const auto& [key, tile] : tiles_) n += static_cast<long>(tile.seen.count());
    return n;
  }

  void WritePly(const std::string& path, const GeodeticPoint& origin) const {
    const long count = size();
    WriteFileAtomically(path, [&](std::ostream& out) {
      char header[1024];
      std::snprintf(header, sizeof(header),
                    "ply\nformat binary_little_endian 1.0\n"
                    "comment pavemap synth ground-truth surface\n"
                    "comment crs local ENU (east, north, up), metres\n"
                    "comment enu_origin latitude_deg %.9f longitude_deg %.9f altitude_m %.4f\n"
                    "comment grid_spacing_m %.4f\n"
                    "comment surface_class 0 asphalt 1 pothole 2 crack 3 patch 4 marking "
                    "5 shoulder 6 kerb\n"
                    "element vertex %ld\nproperty double x\nproperty double y\n"
                    "property double z\nproperty uchar surface_class\nend_header\n",
                    origin.latitude_deg, origin.longitude_deg, origin.altitude_m, spacing_,
                    count);
      out << header;
      for (const auto& [key, tile] : tiles_) {
        for (int index = 0; index < 64 * 64; ++index) {
          if (!tile.seen[index]) continue;
          const int64_t i = key.first * 64 + index / 64;
          const int64_t j = key.second * 64 + index % 64;
          const double xyz[3] = {i * spacing_, j * spacing_, static_cast<double>(tile.z[index])};
          out.write(reinterpret_cast<const char*>(xyz), sizeof(xyz));
          out.write(reinterpret_cast<const char*>(&tile.cls[index]), 1);
        }
      }
    });
  }

 private:
  static int64_t FloorDiv64(int64_t a) { return a >= 0 ? a / 64 : -((-a + 63) / 64); }
  struct Tile {
    std::bitset<64 * 64> seen;
    std::array<float, 64 * 64> z{};
    std::array<uint8_t, 64 * 64> cls{};
  };
  double spacing_;
  std::map<std::pair<int64_t, int64_t>, Tile> tiles_;
};

}  // namespace

// ---------------------------------------------------------------------------------------------
// Options.

void SynthFlightOptions::Check() const {
  if (name.empty() || name.find('/') != std::string::npos) {
    throw std::invalid_argument("field 'name': expected a non-empty directory name");
  }
  if (seed < 0) throw std::invalid_argument("field 'seed': expected >= 0");
  if (!(duration_s > 0.0 && duration_s <= 3600.0)) {
    throw std::invalid_argument("field 'duration_s': expected a value in (0, 3600]");
  }
  if (!(fps > 0.0 && fps <= 240.0)) throw std::invalid_argument("field 'fps': expected (0, 240]");
  if (disparity_every_n < 0) throw std::invalid_argument("field 'disparity_every_n': expected >= 0");
  if (!(surface_grid_m >= 0.005 && surface_grid_m <= 1.0)) {
    throw std::invalid_argument("field 'surface_grid_m': expected a value in [0.005, 1]");
  }
  scene.Check();
  trajectory.Check();
  camera.Check();
  gps.Check();
}

int SynthFlightOptions::NumFrames() const {
  const int all = static_cast<int>(std::floor(duration_s * fps + 1e-9)) + 1;
  return max_frames >= 0 ? std::min(all, max_frames) : all;
}

nlohmann::ordered_json SynthFlightOptionsToJson(const SynthFlightOptions& options) {
  nlohmann::ordered_json j;
  j["name"] = options.name;
  j["seed"] = options.seed;
  j["duration_s"] = options.duration_s;
  j["fps"] = options.fps;
  j["camera_path"] = options.camera_path;
  j["disparity_every_n"] = options.disparity_every_n;
  j["write_surface"] = options.write_surface;
  j["surface_grid_m"] = options.surface_grid_m;
  j["max_frames"] = options.max_frames;
  j["scene"] = RoadSceneOptionsToJson(options.scene);
  j["trajectory"] = TrajectoryOptionsToJson(options.trajectory);
  j["camera"] = CameraEffectsOptionsToJson(options.camera);
  j["gps"] = GpsSimOptionsToJson(options.gps);
  return j;
}

void SynthFlightOptionsFromJson(const nlohmann::json& json, const std::string& context,
                                SynthFlightOptions* options) {
  JsonObjectReader reader(json, context);
  reader.Read("name", &options->name);
  reader.Read("seed", &options->seed);
  reader.Read("duration_s", &options->duration_s);
  reader.Read("fps", &options->fps);
  reader.Read("camera_path", &options->camera_path);
  reader.Read("disparity_every_n", &options->disparity_every_n);
  reader.Read("write_surface", &options->write_surface);
  reader.Read("surface_grid_m", &options->surface_grid_m);
  reader.Read("max_frames", &options->max_frames);
  if (const nlohmann::json* j = reader.Take("scene")) {
    RoadSceneOptionsFromJson(*j, context + ": section 'scene'", &options->scene);
  }
  if (const nlohmann::json* j = reader.Take("trajectory")) {
    TrajectoryOptionsFromJson(*j, context + ": section 'trajectory'", &options->trajectory);
  }
  if (const nlohmann::json* j = reader.Take("camera")) {
    CameraEffectsOptionsFromJson(*j, context + ": section 'camera'", &options->camera);
  }
  if (const nlohmann::json* j = reader.Take("gps")) {
    GpsSimOptionsFromJson(*j, context + ": section 'gps'", &options->gps);
  }
  reader.Finish();
}

const char* ToString(SynthPreset preset) {
  switch (preset) {
    case SynthPreset::kDemo: return "demo";
    case SynthPreset::kBenchmark: return "benchmark";
  }
  return "unknown";
}

SynthPreset ParseSynthPreset(const std::string& name, const std::string& context) {
  if (name == "demo") return SynthPreset::kDemo;
  if (name == "benchmark") return SynthPreset::kBenchmark;
  throw InputError(context + ": unknown synth preset '" + name + "' (expected demo or benchmark)");
}

std::vector<SynthFlightOptions> PresetFlights(SynthPreset preset) {
  std::vector<SynthFlightOptions> flights;
  if (preset == SynthPreset::kDemo) {
    SynthFlightOptions demo;
    demo.name = "demo";
    demo.seed = 1;
    demo.duration_s = 20.0;
    flights.push_back(demo);
    return flights;
  }
  // The benchmark set: heights from 2.5 m (disparity ~9 px) up to 7 m (~3 px, where the road
  // scene is most degenerate), speeds up to 3.5 m/s, 1 to 3 minutes, one flight with motion
  // blur, an illumination change and a GPS outage, one with GPS outliers and a lever arm.
  struct Spec {
    const char* name;
    int seed;
    double duration_s, height_m, speed_mps, tilt_deg;
  };
  const Spec specs[] = {
      {"bench_h2.5_v1.5_s11", 11, 60.0, 2.5, 1.5, 0.0},
      {"bench_h3_v2_s12", 12, 90.0, 3.0, 2.0, 5.0},
      {"bench_h4_v3_outliers_s13", 13, 180.0, 4.0, 3.0, 0.0},
      {"bench_h5.5_v3.5_s14", 14, 60.0, 5.5, 3.5, 10.0},
      {"bench_h7_v2.5_s15", 15, 60.0, 7.0, 2.5, 0.0},
      {"bench_h3_v3_blur_outage_s16", 16, 60.0, 3.0, 3.0, 0.0},
  };
  for (const Spec& spec : specs) {
    SynthFlightOptions f;
    f.name = spec.name;
    f.seed = spec.seed;
    f.duration_s = spec.duration_s;
    f.trajectory.height_m = spec.height_m;
    f.trajectory.height_variation_m = std::min(0.5, 0.12 * spec.height_m);
    f.trajectory.speed_mps = spec.speed_mps;
    f.trajectory.camera_tilt_deg = spec.tilt_deg;
    flights.push_back(f);
  }
  // Motion blur (8 ms exposure: ~3.5 px at 3 m and 3 m/s), a 30 % light drop from 40 s and
  // a 15 s GPS outage.
  SynthFlightOptions& blur = flights[5];
  blur.camera.motion_blur_exposure_s = 0.008;
  blur.camera.illumination_drop = 0.3;
  blur.camera.illumination_change_start_s = 40.0;
  blur.gps.outage_start_s = 20.0;
  blur.gps.outage_duration_s = 15.0;
  // The 3-minute flight: GPS outliers and an antenna 8 cm behind and 5 cm above the camera.
  SynthFlightOptions& outliers = flights[2];
  outliers.gps.outlier_probability = 0.01;
  outliers.gps.lever_arm_m = {0.0, 0.08, -0.05};
  return flights;
}

void SynthOptions::Check() const {
  if (output_dir.empty()) throw std::invalid_argument("output directory: expected a path");
  if (duration_s == 0.0) throw std::invalid_argument("duration: expected > 0");
}

std::vector<SynthFlightOptions> ResolveSynthFlights(const SynthOptions& options) {
  std::vector<SynthFlightOptions> flights = PresetFlights(options.preset);
  nlohmann::json config;
  if (!options.config_path.empty()) config = ReadJsonFile(options.config_path);
  for (SynthFlightOptions& flight : flights) {
    if (!options.config_path.empty()) SynthFlightOptionsFromJson(config, options.config_path, &flight);
    if (options.seed >= 0) {
      flight.seed = flights.size() == 1 ? options.seed : flight.seed + options.seed;
    }
    if (options.duration_s > 0.0) flight.duration_s = options.duration_s;
    if (!options.texture_dir.empty()) flight.scene.texture_dir = options.texture_dir;
    if (options.max_frames >= 0) flight.max_frames = options.max_frames;
    try {
      flight.Check();
    } catch (const std::invalid_argument& error) {
      throw InputError("synth flight '" + flight.name + "': " + error.what());
    }
  }
  return flights;
}

StereoRig SynthCameraRig(const std::string& camera_path) {
  if (camera_path.empty()) return StereoRig{};  // the D435i defaults of StereoRig
  const Calibration calibration = ReadCalibrationJson(camera_path);
  if (calibration.needs_rectification) {
    ThrowInputError(camera_path, "synth renders rectified pinhole rigs only (camera_model 'pinhole')");
  }
  return calibration.rig;
}

// ---------------------------------------------------------------------------------------------
// SynthWorld.

SynthWorld::SynthWorld(const SynthFlightOptions& options) : options_(options) {
  options_.Check();
  rig_ = SynthCameraRig(options_.camera_path);
  rig_.gps_lever_arm_m = options_.gps.lever_arm();
  const double start = options_.trajectory.start_s_m;
  const double length = options_.trajectory.speed_mps *
                        (1.0 + options_.trajectory.speed_variation) * 1.1 * options_.duration_s;
  const uint64_t seed = static_cast<uint64_t>(options_.seed);
  RoadSceneOptions scene_options = options_.scene;
  if (scene_options.texture_prefilter_m < 0.0) {
    // Half the ground footprint of a pixel at the nominal height.
    scene_options.texture_prefilter_m =
        std::min(0.012, 0.5 * options_.trajectory.height_m / rig_.fx);
  }
  if (scene_options.raster_half_width_m < 0.0) {
    // The widest lateral reach of the image footprint (corner rays at the highest point,
    // with tilt, roll and yaw wander) plus the weave and a margin.
    const TrajectoryOptions& t = options_.trajectory;
    const double half_diagonal =
        std::hypot(std::max(rig_.cx, rig_.width - rig_.cx) / rig_.fx,
                   std::max(rig_.cy, rig_.height - rig_.cy) / rig_.fy);
    const double angle = std::atan(half_diagonal) + (std::abs(t.camera_tilt_deg) + 8.0) * M_PI / 180.0;
    const double reach = (t.height_m + t.height_variation_m + 0.3) * std::tan(angle);
    scene_options.raster_half_width_m =
        std::clamp(reach + t.weave_m + 1.0, scene_options.road_half_width_m + 1.5, 14.0);
  }
  scene_ = std::make_unique<RoadScene>(scene_options, seed, start - 20.0, start + length + 20.0);
  trajectory_ = std::make_unique<UavTrajectory>(options_.trajectory, *scene_, seed);
  renderer_ = std::make_unique<StereoRenderer>(scene_.get(), rig_, options_.camera, seed);
}

SynthWorld::~SynthWorld() = default;

Eigen::Vector3d SynthWorld::AntennaAt(double t) const {
  return WorldFromLeft(t) * rig_.gps_lever_arm_m;
}

void SynthWorld::RenderFrame(int i, cv::Mat* left, cv::Mat* right, cv::Mat* disparity) {
  renderer_->RenderFrame(i, FrameTime(i),
                         [this](double t) { return trajectory_->WorldFromLeftCamera(t); }, left,
                         right, disparity);
}

// ---------------------------------------------------------------------------------------------
// Writing a flight.

SynthFlightSummary RenderSynthFlight(const SynthFlightOptions& options,
                                     const std::string& flight_dir) {
  namespace fs = std::filesystem;
  Timer total_timer;
  SynthWorld world(options);
  const StereoRig& rig = world.rig();
  CreateDirectories(flight_dir + "/left");
  CreateDirectories(flight_dir + "/right");
  CreateDirectories(flight_dir + "/groundtruth");
  if (options.disparity_every_n > 0) CreateDirectories(flight_dir + "/groundtruth/disparity");
  WriteCalibrationJson(flight_dir + "/calibration.json", rig);
  WriteJsonFile(flight_dir + "/groundtruth/synth_options.json", SynthFlightOptionsToJson(options));

  const int n = options.NumFrames();
  LOG(INFO) << "synth: flight '" << options.name << "' -> " << flight_dir << ": " << n
            << " frames at " << options.fps << " fps, seed " << options.seed << ", height "
            << options.trajectory.height_m << " m, speed " << options.trajectory.speed_mps
            << " m/s" << (options.scene.texture_dir.empty() ? ", procedural texture"
                                                            : ", photo texture");
  std::vector<StampedPose> poses;
  std::string frames_csv = "timestamp_s,left,right\n";
  SurfaceGrid surface(options.surface_grid_m);
  double s_min = 1e300, s_max = -1e300;
  ProgressReporter progress("synth " + options.name, n);
  double render_seconds = 0.0;
  cv::Mat left, right, disparity;
  for (int i = 0; i < n; ++i) {
    const double t = world.FrameTime(i);
    Timer render_timer;
    world.RenderFrame(i, &left, &right, &disparity);
    render_seconds += render_timer.ElapsedSeconds();
    const Rigid3d world_from_left = world.WorldFromLeft(t);
    poses.push_back({t, world_from_left});
    const std::string name = FrameName(i);
    char row[96];
    std::snprintf(row, sizeof(row), "%.6f,left/%s,right/%s\n", t, name.c_str(), name.c_str());
    frames_csv += row;
    WritePng(flight_dir + "/left/" + name, left);
    WritePng(flight_dir + "/right/" + name, right);
    if (options.disparity_every_n > 0 && i % options.disparity_every_n == 0) {
      cv::Mat encoded(disparity.size(), CV_16U);
      for (int v = 0; v < disparity.rows; ++v) {
        const float* d = disparity.ptr<float>(v);
        uint16_t* e = encoded.ptr<uint16_t>(v);
        for (int u = 0; u < disparity.cols; ++u) {
          e[u] = d[u] > 0.0f ? static_cast<uint16_t>(std::clamp<long>(std::lround(d[u] * 256.0), 1, 65535))
                             : 0;
        }
      }
      WritePng(flight_dir + "/groundtruth/disparity/" + name, encoded);
    }
    // The cells of the true surface this image saw (every 4th pixel is dense enough for a
    // 5 cm grid up to ~10 m height), sampled while their chunks are cached.
    if (options.write_surface) {
      for (int v = 0; v < disparity.rows; v += 4) {
        const float* d = disparity.ptr<float>(v);
        for (int u = 0; u < disparity.cols; u += 4) {
          if (d[u] <= 0.0f) continue;
          const Eigen::Vector3d p = world_from_left * rig.Backproject(u, v, d[u]);
          int64_t ci = 0, cj = 0;
          if (!surface.Mark(p.x(), p.y(), &ci, &cj)) continue;
          const double x = ci * surface.spacing();
          const double y = cj * surface.spacing();
          const RoadCoordinates rc = world.scene().Coordinates(x, y);
          s_min = std::min(s_min, rc.s);
          s_max = std::max(s_max, rc.s);
          surface.Set(ci, cj, static_cast<float>(world.SurfaceHeight(x, y)),
                      static_cast<uint8_t>(world.SurfaceClassAt(x, y)));
        }
      }
    }
    progress.Update(i + 1);
  }
  progress.Finish();
  WriteFileAtomically(flight_dir + "/frames.csv", frames_csv);
  WriteTumTrajectory(flight_dir + "/groundtruth/poses.tum", poses);

  const double gps_duration = (n - 1) / options.fps;
  const SimulatedGps gps = SimulateGps(options.gps, gps_duration,
                                       [&world](double t) { return world.AntennaAt(t); },
                                       static_cast<uint64_t>(options.seed));
  WriteGpsCsv(flight_dir + "/gps.csv", gps.fixes);

  nlohmann::ordered_json origin;
  origin["latitude_deg"] = options.gps.origin_latitude_deg;
  origin["longitude_deg"] = options.gps.origin_longitude_deg;
  origin["altitude_m"] = options.gps.origin_altitude_m;
  WriteJsonFile(flight_dir + "/groundtruth/origin.json", origin);

  if (s_min > s_max) {
    s_min = options.trajectory.start_s_m - 10.0;
    s_max = options.trajectory.start_s_m + 10.0;
  }
  WriteJsonFile(flight_dir + "/groundtruth/damage.json", world.scene().DamageToJson(s_min, s_max));
  if (options.write_surface) {
    surface.WritePly(flight_dir + "/groundtruth/surface.ply", options.gps.origin());
  }

  SynthFlightSummary summary;
  summary.flight_dir = flight_dir;
  summary.num_frames = n;
  summary.num_gps_fixes = static_cast<int>(gps.fixes.size());
  summary.num_surface_points = options.write_surface ? surface.size() : 0;
  summary.render_seconds = render_seconds;
  summary.total_seconds = total_timer.ElapsedSeconds();
  LOG(INFO) << "synth: wrote " << flight_dir << ": " << n << " frames, "
            << summary.num_gps_fixes << " GPS fixes, " << summary.num_surface_points
            << " surface points; rendering " << render_seconds << " s ("
            << n / std::max(render_seconds, 1e-9) << " stereo frames/s), total "
            << summary.total_seconds << " s";
  (void)fs::path();
  return summary;
}

std::vector<SynthFlightSummary> RunSynth(const SynthOptions& options) {
  try {
    options.Check();
  } catch (const std::invalid_argument& error) {
    throw InputError(std::string("synth: ") + error.what());
  }
  const std::vector<SynthFlightOptions> flights = ResolveSynthFlights(options);
  std::vector<SynthFlightSummary> summaries;
  for (const SynthFlightOptions& flight : flights) {
    const std::string dir = options.preset == SynthPreset::kBenchmark
                                ? options.output_dir + "/" + flight.name
                                : options.output_dir;
    summaries.push_back(RenderSynthFlight(flight, dir));
  }
  return summaries;
}

}  // namespace pavemap
