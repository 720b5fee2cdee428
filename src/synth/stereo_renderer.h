#pragma once

// Renders the rectified stereo pair of a RoadScene by casting every pixel's ray onto the
// heightfield (a few secant steps from the neighbouring pixel's depth, a bracketing search
// where that fails, and an exact test for the kerb's vertical face), then applies the camera:
// auto-exposure gain, optional illumination change, vignetting, defocus, optional motion blur,
// shot and read noise, 8-bit quantisation. Rows are independent work items, so the result
// does not depend on the number of threads.

#include <cstdint>
#include <functional>
#include <nlohmann/json_fwd.hpp>
#include <opencv2/core/mat.hpp>
#include <string>

#include "core/rigid3d.h"
#include "core/stereo_rig.h"

namespace pavemap {

class RoadScene;

struct CameraEffectsOptions {
  // Digital numbers per unit radiance (flat asphalt has radiance ~0.25, so ~90 DN).
  double exposure_dn = 360.0;
  // Slow auto-exposure gain variation (+-, fraction) and its period (s).
  double auto_exposure_variation = 0.08;
  double auto_exposure_period_s = 14.0;
  // Vignetting: relative fall-off at the image corners.
  double vignetting = 0.25;
  // Defocus: Gaussian sigma (pixels); 0 = sharp.
  double defocus_sigma_px = 0.6;
  // Noise: read noise (DN) and shot noise as DN^2 of variance per DN of signal.
  double read_noise_dn = 1.5;
  double shot_noise_dn2_per_dn = 0.04;
  // Motion blur: exposure time (s) integrated with `motion_blur_samples` sub-frames; 0 = off.
  double motion_blur_exposure_s = 0.0;
  int motion_blur_samples = 5;
  // Global illumination change (a cloud): light drops by `illumination_drop` between
  // illumination_change_start_s and +illumination_change_duration_s and comes back over the
  // same time later. Drop 0 = off.
  double illumination_drop = 0.0;
  double illumination_change_start_s = 5.0;
  double illumination_change_duration_s = 3.0;

  void Check() const;
};
nlohmann::ordered_json CameraEffectsOptionsToJson(const CameraEffectsOptions& options);
void CameraEffectsOptionsFromJson(const nlohmann::json& json, const std::string& context,
                                  CameraEffectsOptions* options);

// What one ideal camera sees: radiance (before camera effects) and depth along the optical
// axis (0 where the ray meets no surface).
struct IdealImage {
  cv::Mat radiance;  // CV_32F
  cv::Mat depth;     // CV_32F, metres (z in the camera frame)
};

class StereoRenderer {
 public:
  StereoRenderer(RoadScene* scene, const StereoRig& rig, const CameraEffectsOptions& effects,
                 uint64_t seed);

  const StereoRig& rig() const { return rig_; }

  // Ideal image of a camera at `world_from_camera` (any camera with the rig's intrinsics).
  IdealImage RenderIdeal(const Rigid3d& world_from_camera);

  // The right camera of the rig: +baseline along the left camera's x axis.
  Rigid3d WorldFromRight(const Rigid3d& world_from_left) const;

  // A full frame at time t: 8-bit left and right images with all camera effects, and the
  // true left disparity (CV_32F pixels, 0 = no surface) when `disparity` is not null.
  // `pose_at` gives world_from_left_camera at any time (sub-frames of motion blur).
  void RenderFrame(int frame_index, double t,
                   const std::function<Rigid3d(double)>& pose_at, cv::Mat* left,
                   cv::Mat* right, cv::Mat* disparity);

  // Ideal (noise-free, effect-free) pair and disparity for a single pose, for tests of other
  // modules that need images without going through files.
  void RenderIdealPair(const Rigid3d& world_from_left, cv::Mat* left_radiance,
                       cv::Mat* right_radiance, cv::Mat* disparity);

  // Global gain (auto-exposure x illumination) at time t.
  double GainAt(double t) const;

 private:
  // Prefetches the chunks the camera can see.
  void PrepareScene(const Rigid3d& world_from_camera);
  cv::Mat ApplyCameraEffects(const cv::Mat& radiance, double gain, uint64_t noise_seed) const;

  RoadScene* scene_;
  StereoRig rig_;
  CameraEffectsOptions effects_;
  uint64_t seed_;
  double exposure_phase_ = 0.0;
  cv::Mat vignette_;  // CV_32F multiplicative
};

}  // namespace pavemap
