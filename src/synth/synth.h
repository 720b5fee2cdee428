#pragma once

// `pavemap synth`: renders synthetic stereo flights over a road with full ground truth, in the
// flight-directory layout of DESIGN.md:
//
//   calibration.json frames.csv left/ right/ gps.csv
//   groundtruth/poses.tum        world_from_left_camera (ENU) for every frame
//   groundtruth/origin.json      ENU origin {latitude_deg, longitude_deg, altitude_m}
//   groundtruth/surface.ply      true surface on a 5 cm ENU grid over the seen area + class
//   groundtruth/damage.json      potholes, cracks, patches, kerbs
//   groundtruth/disparity/NNNNNN.png  true left disparity x256 (uint16, 0 = no surface)
//   groundtruth/synth_options.json    every option used
//
// SynthWorld is the in-memory API for other modules' tests: render a pair for any pose, ask
// the true height of the surface, the true disparity of a frame.

#include <cstdint>
#include <memory>
#include <nlohmann/json_fwd.hpp>
#include <opencv2/core/mat.hpp>
#include <string>
#include <vector>

#include "core/rigid3d.h"
#include "core/stereo_rig.h"
#include "synth/gps_simulator.h"
#include "synth/road_scene.h"
#include "synth/stereo_renderer.h"
#include "synth/uav_trajectory.h"

namespace pavemap {

struct SynthFlightOptions {
  // Directory name of the flight inside a preset's output root.
  std::string name = "demo";
  // Seed of everything random (scene, trajectory, GPS errors, image noise).
  int seed = 1;
  // Flight duration (s); frames at i / fps from 0.
  double duration_s = 20.0;
  double fps = 30.0;
  // Calibration JSON of the rectified rig; empty: the built-in RealSense D435i
  // (configs/cameras/realsense_d435i.json: 824x449, f = 425 px, b = 0.05 m).
  std::string camera_path;
  // Write the true disparity of every Nth frame (0 = never).
  int disparity_every_n = 10;
  // Write groundtruth/surface.ply, with this grid spacing (m).
  bool write_surface = true;
  double surface_grid_m = 0.05;
  // Stop after this many frames (< 0: all); for quick runs and tests.
  int max_frames = -1;

  RoadSceneOptions scene;
  TrajectoryOptions trajectory;
  CameraEffectsOptions camera;
  GpsSimOptions gps;

  void Check() const;
  int NumFrames() const;
};
nlohmann::ordered_json SynthFlightOptionsToJson(const SynthFlightOptions& options);
void SynthFlightOptionsFromJson(const nlohmann::json& json, const std::string& context,
                                SynthFlightOptions* options);

enum class SynthPreset {
  kDemo,       // one 20 s flight at ~3 m, ~2 m/s (scripts/demo.sh)
  kBenchmark,  // the flight set of the accuracy and speed benchmarks (one directory each)
};
const char* ToString(SynthPreset preset);
SynthPreset ParseSynthPreset(const std::string& name, const std::string& context);

// The flights of a preset, with their default options.
std::vector<SynthFlightOptions> PresetFlights(SynthPreset preset);

struct SynthOptions {
  // Output: the flight directory (demo) or the root of one directory per flight (benchmark).
  std::string output_dir;
  SynthPreset preset = SynthPreset::kDemo;
  // Optional JSON file of SynthFlightOptions fields applied on top of each preset flight
  // (unknown keys are errors).
  std::string config_path;
  // Overrides; negative / empty: keep the preset's value. For several flights the seed is
  // added to each flight's own seed.
  int seed = -1;
  double duration_s = -1.0;
  std::string texture_dir;
  int max_frames = -1;

  void Check() const;
};

// The flights RunSynth would render for these options (after overrides).
std::vector<SynthFlightOptions> ResolveSynthFlights(const SynthOptions& options);

struct SynthFlightSummary {
  std::string flight_dir;
  int num_frames = 0;
  int num_gps_fixes = 0;
  long num_surface_points = 0;
  double render_seconds = 0.0;  // rendering alone
  double total_seconds = 0.0;   // including encoding and writing
};

std::vector<SynthFlightSummary> RunSynth(const SynthOptions& options);

// One flight into `flight_dir`.
SynthFlightSummary RenderSynthFlight(const SynthFlightOptions& options,
                                     const std::string& flight_dir);

// A flight's world in memory.
class SynthWorld {
 public:
  explicit SynthWorld(const SynthFlightOptions& options);
  ~SynthWorld();

  const SynthFlightOptions& options() const { return options_; }
  const StereoRig& rig() const { return rig_; }
  RoadScene& scene() { return *scene_; }
  const UavTrajectory& trajectory() const { return *trajectory_; }
  StereoRenderer& renderer() { return *renderer_; }

  int num_frames() const { return options_.NumFrames(); }
  double FrameTime(int i) const { return i / options_.fps; }
  Rigid3d WorldFromLeft(double t) const { return trajectory_->WorldFromLeftCamera(t); }
  // GPS antenna position (ENU) at time t: the lever arm carried by the left camera.
  Eigen::Vector3d AntennaAt(double t) const;

  // Frame i with all camera effects: 8-bit images, true disparity (CV_32F, 0 = none).
  void RenderFrame(int i, cv::Mat* left, cv::Mat* right, cv::Mat* disparity);
  // The true surface height z = h(x, y) (ENU) and its class.
  double SurfaceHeight(double x, double y) { return scene_->Height(x, y); }
  SurfaceClass SurfaceClassAt(double x, double y) { return scene_->ClassAt(x, y); }

 private:
  SynthFlightOptions options_;
  StereoRig rig_;
  std::unique_ptr<RoadScene> scene_;
  std::unique_ptr<UavTrajectory> trajectory_;
  std::unique_ptr<StereoRenderer> renderer_;
};

// Reads the rig of `camera_path` (or the built-in D435i when empty).
StereoRig SynthCameraRig(const std::string& camera_path);

}  // namespace pavemap
