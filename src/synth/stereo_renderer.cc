#include "synth/stereo_renderer.h"

#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <stdexcept>

#include "core/json_fields.h"
#include "synth/noise.h"
#include "synth/road_scene.h"

namespace pavemap {
namespace {

constexpr double kPi = 3.14159265358979323846;
// Height tolerance of the ray-surface intersection (m).
constexpr double kHitTolerance = 1e-4;  // 0.1 mm: < 1e-3 px of disparity at 2.5 m
// Radiance of rays that meet no surface (near-horizontal rays of strongly tilted cameras).
constexpr float kSkyRadiance = 0.7f;

void RequireRange(const char* field, double value, double lo, double hi) {
  if (!(value >= lo && value <= hi)) {
    throw std::invalid_argument(std::string("field '") + field + "': expected a value in [" +
                                std::to_string(lo) + ", " + std::to_string(hi) + "], got " +
                                std::to_string(value));
  }
}

// Casts the rays of one camera onto the scene.
class RayCaster {
 public:
  RayCaster(const RoadScene::View& view, const StereoRig& rig, const Rigid3d& world_from_camera,
            double z_min, double z_max, bool kerb_possible)
      : view_(view),
        scene_(view.scene()),
        rig_(rig),
        rotation_(world_from_camera.rotation.toRotationMatrix()),
        origin_(world_from_camera.translation),
        z_min_(z_min),
        z_max_(z_max),
        kerb_possible_(kerb_possible) {
    origin_rc_ = scene_.Coordinates(origin_.x(), origin_.y());
    z_ref_ = view_.Height(origin_rc_);
  }

  // Fills one image row of radiance and depth.
  void CastRow(int v, float* radiance, float* depth) const {
    // The guess is extrapolated from the two previous pixels of the row: on the smooth
    // surface it is already within tolerance, so most pixels cost one evaluation.
    double guess = -1.0, previous = -1.0;
    const double y_n = (v - rig_.cy) / rig_.fy;
    for (int u = 0; u < rig_.width; ++u) {
      const Eigen::Vector3d ray = rotation_ * Eigen::Vector3d((u - rig_.cx) / rig_.fx, y_n, 1.0);
      if (ray.z() > -1e-3) {
        radiance[u] = kSkyRadiance;
        depth[u] = 0.0f;
        continue;
      }
      if (guess <= 0.0) guess = (z_ref_ - origin_.z()) / ray.z();
      double t = 0.0;
      RoadCoordinates rc;
      bool face = false;
      if (!Intersect(ray, guess, &t, &rc, &face)) {
        radiance[u] = kSkyRadiance;
        depth[u] = 0.0f;
        guess = previous = -1.0;
        continue;
      }
      guess = previous > 0.0 ? 2.0 * t - previous : t;
      previous = t;
      depth[u] = static_cast<float>(t);
      radiance[u] = static_cast<float>(face ? FaceRadiance(rc) : SurfaceRadiance(rc));
    }
  }

 private:
  double Height(const Eigen::Vector3d& ray, double t, int kerb_side, RoadCoordinates* rc) const {
    const double x = origin_.x() + t * ray.x();
    const double y = origin_.y() + t * ray.y();
    *rc = scene_.Coordinates(x, y);
    return view_.Height(*rc, kerb_side);
  }
  // g(t) = ray height above the surface.
  double Gap(const Eigen::Vector3d& ray, double t, int kerb_side, RoadCoordinates* rc) const {
    return origin_.z() + t * ray.z() - Height(ray, t, kerb_side, rc);
  }

  // Secant iteration from the guess; false when it does not converge.
  bool Secant(const Eigen::Vector3d& ray, double guess, double* t_out, RoadCoordinates* rc) const {
    double t0 = guess;
    double g0 = Gap(ray, t0, 0, rc);
    if (std::abs(g0) < kHitTolerance) {
      *t_out = t0;
      return true;
    }
    double t1 = t0 - g0 / ray.z();  // the root if the surface were flat at this height
    for (int it = 0; it < 8; ++it) {
      if (!(t1 > 0.0) || !std::isfinite(t1)) return false;
      const double g1 = Gap(ray, t1, 0, rc);
      if (std::abs(g1) < kHitTolerance) {
        *t_out = t1;
        return true;
      }
      const double denominator = g1 - g0;
      if (std::abs(denominator) < 1e-14) return false;
      const double t2 = t1 - g1 * (t1 - t0) / denominator;
      t0 = t1;
      g0 = g1;
      t1 = t2;
    }
    return false;
  }

  // The first crossing of the surface in [t_a, t_b] by marching in 5 mm height steps and
  // bisecting, with the kerb side fixed (0: by position).
  bool FirstRoot(const Eigen::Vector3d& ray, double t_a, double t_b, int kerb_side,
                 double* t_out, RoadCoordinates* rc) const {
    const double step = 0.005 / -ray.z();
    const int steps = std::max(1, static_cast<int>(std::ceil((t_b - t_a) / step)));
    double lo = t_a;
    double g_lo = Gap(ray, lo, kerb_side, rc);
    if (g_lo <= 0.0) {
      *t_out = lo;
      return true;
    }
    for (int i = 1; i <= steps; ++i) {
      double hi = std::min(t_b, t_a + i * step);
      const double g_hi = Gap(ray, hi, kerb_side, rc);
      if (g_hi <= 0.0) {
        for (int it = 0; it < 30; ++it) {
          const double mid = 0.5 * (lo + hi);
          if (Gap(ray, mid, kerb_side, rc) > 0.0) lo = mid; else hi = mid;
        }
        *t_out = hi;
        Gap(ray, hi, kerb_side, rc);
        return true;
      }
      lo = hi;
      g_lo = g_hi;
    }
    return false;
  }

  bool Intersect(const Eigen::Vector3d& ray, double guess, double* t, RoadCoordinates* rc,
                 bool* face) const {
    *face = false;
    const double t_top = std::max(1e-3, (z_max_ - origin_.z()) / ray.z());
    const double t_bottom = (z_min_ - origin_.z()) / ray.z();
    if (!Secant(ray, guess, t, rc) || *t < t_top * 0.999 || *t > t_bottom * 1.001) {
      if (!FirstRoot(ray, t_top, t_bottom, 0, t, rc)) return false;
    }
    if (!kerb_possible_) return true;
    // The kerb is a discontinuity of the heightfield at d = kerb_line_d: check whether the
    // ray crosses that line before the hit and what it meets there.
    const double line = scene_.kerb_line_d();
    const double d_origin = origin_rc_.d - line;
    const double d_hit = rc->d - line;
    if (d_origin * d_hit >= 0.0) return true;
    // d along the ray is nearly linear; regula falsi on [0, t].
    double a = 0.0, fa = d_origin, b = *t, fb = d_hit;
    double t_cross = b;
    RoadCoordinates rc_cross;
    for (int it = 0; it < 30; ++it) {
      t_cross = b - fb * (b - a) / (fb - fa);
      const Eigen::Vector3d p = origin_ + t_cross * ray;
      rc_cross = scene_.Coordinates(p.x(), p.y());
      const double f = rc_cross.d - line;
      if (std::abs(f) < 1e-6) break;
      if ((f < 0.0) == (fa < 0.0)) {
        a = t_cross;
        fa = f;
      } else {
        b = t_cross;
        fb = f;
      }
    }
    if (scene_.KerbHeightAt(rc_cross.s) <= 0.0) return true;
    const int near_side = d_origin > 0.0 ? -1 : 1;
    const double z_cross = origin_.z() + t_cross * ray.z();
    const double h_near = view_.Height(rc_cross, near_side);
    const double h_far = view_.Height(rc_cross, -near_side);
    if (z_cross < h_near) {
      // Below the near side before the line: the true hit is on the near side.
      return FirstRoot(ray, t_top, t_cross, near_side, t, rc);
    }
    if (z_cross < h_far) {
      *t = t_cross;
      *rc = rc_cross;
      *face = true;
    }
    return true;
  }

  double SurfaceRadiance(const RoadCoordinates& rc) const {
    const RoadScene::Chunk* chunk = view_.ChunkFor(rc.s);
    if (chunk == nullptr) return 0.2;
    return RoadScene::DetailRadiance(*chunk, rc.s, rc.d);
  }

  double FaceRadiance(const RoadCoordinates& rc) const {
    // The face looks towards the road (+d); concrete with a little texture along s.
    const double heading = scene_.HeadingAt(rc.foot_x);
    const Eigen::Vector3d normal(-std::sin(heading), std::cos(heading), 0.0);
    const double texture = 0.9 + 0.2 * synth_internal::ValueNoise(rc.s, 0.0, 0.01, scene_.seed());
    return scene_.KerbFaceAlbedo() * texture * scene_.Shading(normal);
  }

  const RoadScene::View& view_;
  const RoadScene& scene_;
  const StereoRig& rig_;
  Eigen::Matrix3d rotation_;
  Eigen::Vector3d origin_;
  RoadCoordinates origin_rc_;
  double z_ref_ = 0.0;
  double z_min_, z_max_;
  bool kerb_possible_;
};

struct VisibleRange {
  double s_min = 1e300, s_max = -1e300;
  double z_min = 1e300, z_max = -1e300;
};

// Footprint of a camera on the base surface from rays along the image border.
void AddFootprint(const RoadScene& scene, const StereoRig& rig, const Rigid3d& world_from_camera,
                  VisibleRange* range) {
  const Eigen::Matrix3d rotation = world_from_camera.rotation.toRotationMatrix();
  const Eigen::Vector3d origin = world_from_camera.translation;
  const RoadCoordinates below = scene.Coordinates(origin.x(), origin.y());
  const double z_ref = scene.BaseHeight(below);
  auto add = [&](double u, double v) {
    const Eigen::Vector3d ray = rotation * Eigen::Vector3d((u - rig.cx) / rig.fx,
                                                           (v - rig.cy) / rig.fy, 1.0);
    // Capped at 60 m for near-horizontal rays.
    const double t = ray.z() < -1e-3 ? std::min(60.0, (z_ref - origin.z()) / ray.z()) : 60.0;
    const Eigen::Vector3d p = origin + t * ray;
    const RoadCoordinates rc = scene.Coordinates(p.x(), p.y());
    range->s_min = std::min(range->s_min, rc.s);
    range->s_max = std::max(range->s_max, rc.s);
    const double z = scene.BaseHeight(rc);
    range->z_min = std::min(range->z_min, z);
    range->z_max = std::max(range->z_max, z);
  };
  const int n = 16;
  for (int i = 0; i <= n; ++i) {
    const double fu = (rig.width - 1) * static_cast<double>(i) / n;
    const double fv = (rig.height - 1) * static_cast<double>(i) / n;
    add(fu, 0.0);
    add(fu, rig.height - 1.0);
    add(0.0, fv);
    add(rig.width - 1.0, fv);
  }
  add(rig.cx, rig.cy);
}

}  // namespace

void CameraEffectsOptions::Check() const {
  RequireRange("exposure_dn", exposure_dn, 1.0, 2000.0);
  RequireRange("auto_exposure_variation", auto_exposure_variation, 0.0, 0.5);
  RequireRange("auto_exposure_period_s", auto_exposure_period_s, 0.5, 1000.0);
  RequireRange("vignetting", vignetting, 0.0, 0.9);
  RequireRange("defocus_sigma_px", defocus_sigma_px, 0.0, 5.0);
  RequireRange("read_noise_dn", read_noise_dn, 0.0, 50.0);
  RequireRange("shot_noise_dn2_per_dn", shot_noise_dn2_per_dn, 0.0, 10.0);
  RequireRange("motion_blur_exposure_s", motion_blur_exposure_s, 0.0, 0.1);
  if (motion_blur_samples < 2 || motion_blur_samples > 32) {
    throw std::invalid_argument("field 'motion_blur_samples': expected 2..32");
  }
  RequireRange("illumination_drop", illumination_drop, 0.0, 0.9);
  RequireRange("illumination_change_start_s", illumination_change_start_s, 0.0, 1e6);
  RequireRange("illumination_change_duration_s", illumination_change_duration_s, 0.01, 1e4);
}

nlohmann::ordered_json CameraEffectsOptionsToJson(const CameraEffectsOptions& options) {
  nlohmann::ordered_json j;
  j["exposure_dn"] = options.exposure_dn;
  j["auto_exposure_variation"] = options.auto_exposure_variation;
  j["auto_exposure_period_s"] = options.auto_exposure_period_s;
  j["vignetting"] = options.vignetting;
  j["defocus_sigma_px"] = options.defocus_sigma_px;
  j["read_noise_dn"] = options.read_noise_dn;
  j["shot_noise_dn2_per_dn"] = options.shot_noise_dn2_per_dn;
  j["motion_blur_exposure_s"] = options.motion_blur_exposure_s;
  j["motion_blur_samples"] = options.motion_blur_samples;
  j["illumination_drop"] = options.illumination_drop;
  j["illumination_change_start_s"] = options.illumination_change_start_s;
  j["illumination_change_duration_s"] = options.illumination_change_duration_s;
  return j;
}

void CameraEffectsOptionsFromJson(const nlohmann::json& json, const std::string& context,
                                  CameraEffectsOptions* options) {
  JsonObjectReader reader(json, context);
  reader.Read("exposure_dn", &options->exposure_dn);
  reader.Read("auto_exposure_variation", &options->auto_exposure_variation);
  reader.Read("auto_exposure_period_s", &options->auto_exposure_period_s);
  reader.Read("vignetting", &options->vignetting);
  reader.Read("defocus_sigma_px", &options->defocus_sigma_px);
  reader.Read("read_noise_dn", &options->read_noise_dn);
  reader.Read("shot_noise_dn2_per_dn", &options->shot_noise_dn2_per_dn);
  reader.Read("motion_blur_exposure_s", &options->motion_blur_exposure_s);
  reader.Read("motion_blur_samples", &options->motion_blur_samples);
  reader.Read("illumination_drop", &options->illumination_drop);
  reader.Read("illumination_change_start_s", &options->illumination_change_start_s);
  reader.Read("illumination_change_duration_s", &options->illumination_change_duration_s);
  reader.Finish();
}

StereoRenderer::StereoRenderer(RoadScene* scene, const StereoRig& rig,
                               const CameraEffectsOptions& effects, uint64_t seed)
    : scene_(scene), rig_(rig), effects_(effects), seed_(seed) {
  rig_.Check();
  effects_.Check();
  synth_internal::Rng rng(seed ^ 0x63616dULL);
  exposure_phase_ = rng.Uniform(0.0, 2.0 * kPi);
  vignette_.create(rig_.height, rig_.width, CV_32F);
  const double r_max2 = std::pow(std::max(rig_.cx, rig_.width - 1 - rig_.cx), 2) +
                        std::pow(std::max(rig_.cy, rig_.height - 1 - rig_.cy), 2);
  for (int v = 0; v < rig_.height; ++v) {
    float* row = vignette_.ptr<float>(v);
    for (int u = 0; u < rig_.width; ++u) {
      const double r2 = (std::pow(u - rig_.cx, 2) + std::pow(v - rig_.cy, 2)) / r_max2;
      row[u] = static_cast<float>(1.0 - effects_.vignetting * r2);
    }
  }
}

Rigid3d StereoRenderer::WorldFromRight(const Rigid3d& world_from_left) const {
  // The right camera's centre is at +baseline on the left camera's x axis, same orientation.
  const Rigid3d left_from_right(Eigen::Quaterniond::Identity(),
                                Eigen::Vector3d(rig_.baseline_m, 0.0, 0.0));
  return world_from_left * left_from_right;
}

double StereoRenderer::GainAt(double t) const {
  const double w = 2.0 * kPi / effects_.auto_exposure_period_s;
  double gain = 1.0 + effects_.auto_exposure_variation *
                          (0.7 * std::sin(w * t + exposure_phase_) +
                           0.3 * std::sin(2.7 * w * t + 2.0 * exposure_phase_));
  if (effects_.illumination_drop > 0.0) {
    const double t0 = effects_.illumination_change_start_s;
    const double dur = effects_.illumination_change_duration_s;
    const double down = synth_internal::SmoothStep(t0, t0 + dur, t);
    const double up = synth_internal::SmoothStep(t0 + 3.0 * dur, t0 + 4.0 * dur, t);
    gain *= 1.0 - effects_.illumination_drop * down * (1.0 - up);
  }
  return gain;
}

IdealImage StereoRenderer::RenderIdeal(const Rigid3d& world_from_camera) {
  VisibleRange range;
  AddFootprint(*scene_, rig_, world_from_camera, &range);
  const int64_t k_min = RoadScene::ChunkIndexOf(range.s_min - 1.0);
  const int64_t k_max = RoadScene::ChunkIndexOf(range.s_max + 1.0);
  // Keep one chunk behind and two ahead: the flight moves on, and the next camera (right,
  // sub-frame, next frame) needs nearly the same range.
  scene_->EvictOutside(k_min - 1, k_max + 2);
  const RoadScene::View view(scene_, k_min, k_max);
  const bool kerb = scene_->HasKerbBetween(range.s_min - 1.0, range.s_max + 1.0);
  const RayCaster caster(view, rig_, world_from_camera, range.z_min - 0.15,
                         range.z_max + 0.05 + scene_->options().kerb_height_m + 0.05, kerb);
  IdealImage image;
  image.radiance.create(rig_.height, rig_.width, CV_32F);
  image.depth.create(rig_.height, rig_.width, CV_32F);
  cv::parallel_for_(cv::Range(0, rig_.height), [&](const cv::Range& rows) {
    for (int v = rows.start; v < rows.end; ++v) {
      caster.CastRow(v, image.radiance.ptr<float>(v), image.depth.ptr<float>(v));
    }
  });
  return image;
}

cv::Mat StereoRenderer::ApplyCameraEffects(const cv::Mat& radiance, double gain,
                                           uint64_t noise_seed) const {
  cv::Mat signal;
  cv::multiply(radiance, vignette_, signal, effects_.exposure_dn * gain);
  if (effects_.defocus_sigma_px > 0.0) {
    cv::GaussianBlur(signal, signal, cv::Size(0, 0), effects_.defocus_sigma_px,
                     effects_.defocus_sigma_px, cv::BORDER_REFLECT);
  }
  cv::Mat out(signal.rows, signal.cols, CV_8U);
  const double read2 = effects_.read_noise_dn * effects_.read_noise_dn;
  const double shot = effects_.shot_noise_dn2_per_dn;
  cv::parallel_for_(cv::Range(0, signal.rows), [&](const cv::Range& rows) {
    for (int v = rows.start; v < rows.end; ++v) {
      synth_internal::Rng rng(synth_internal::Hash3(v, 0, noise_seed));
      const float* in = signal.ptr<float>(v);
      uint8_t* dst = out.ptr<uint8_t>(v);
      for (int u = 0; u < signal.cols; ++u) {
        // Irwin-Hall(4) rescaled to unit variance: close to Gaussian, cheap and portable.
        const double n = (rng.Unit() + rng.Unit() + rng.Unit() + rng.Unit() - 2.0) * 1.7320508;
        const double value = in[u];
        const double sigma = std::sqrt(read2 + shot * std::max(0.0, value));
        dst[u] = cv::saturate_cast<uint8_t>(std::lround(value + sigma * n));
      }
    }
  });
  return out;
}

void StereoRenderer::RenderFrame(int frame_index, double t,
                                 const std::function<Rigid3d(double)>& pose_at, cv::Mat* left,
                                 cv::Mat* right, cv::Mat* disparity) {
  const Rigid3d world_from_left = pose_at(t);
  IdealImage left_ideal = RenderIdeal(world_from_left);
  IdealImage right_ideal = RenderIdeal(WorldFromRight(world_from_left));
  if (effects_.motion_blur_exposure_s > 0.0) {
    // Average sub-frames over the exposure, centred on t; with an odd count the middle one is
    // the frame already rendered (which also gives the depth at t).
    const int n = effects_.motion_blur_samples;
    cv::Mat left_sum = cv::Mat::zeros(left_ideal.radiance.size(), CV_32F);
    cv::Mat right_sum = cv::Mat::zeros(right_ideal.radiance.size(), CV_32F);
    for (int i = 0; i < n; ++i) {
      const double dt = (static_cast<double>(i) / (n - 1) - 0.5) * effects_.motion_blur_exposure_s;
      if (2 * i == n - 1) {
        left_sum += left_ideal.radiance;
        right_sum += right_ideal.radiance;
        continue;
      }
      const Rigid3d pose = pose_at(t + dt);
      left_sum += RenderIdeal(pose).radiance;
      right_sum += RenderIdeal(WorldFromRight(pose)).radiance;
    }
    left_ideal.radiance = left_sum / n;
    right_ideal.radiance = right_sum / n;
  }
  const double gain = GainAt(t);
  if (left != nullptr) {
    *left = ApplyCameraEffects(left_ideal.radiance, gain,
                               synth_internal::Hash3(frame_index, 0, seed_ ^ 0x6e6f697365ULL));
  }
  if (right != nullptr) {
    *right = ApplyCameraEffects(right_ideal.radiance, gain,
                                synth_internal::Hash3(frame_index, 1, seed_ ^ 0x6e6f697365ULL));
  }
  if (disparity != nullptr) {
    disparity->create(rig_.height, rig_.width, CV_32F);
    const double fb = rig_.fx * rig_.baseline_m;
    for (int v = 0; v < rig_.height; ++v) {
      const float* z = left_ideal.depth.ptr<float>(v);
      float* d = disparity->ptr<float>(v);
      for (int u = 0; u < rig_.width; ++u) d[u] = z[u] > 0.0f ? static_cast<float>(fb / z[u]) : 0.0f;
    }
  }
}

void StereoRenderer::RenderIdealPair(const Rigid3d& world_from_left, cv::Mat* left_radiance,
                                     cv::Mat* right_radiance, cv::Mat* disparity) {
  IdealImage left = RenderIdeal(world_from_left);
  if (right_radiance != nullptr) *right_radiance = RenderIdeal(WorldFromRight(world_from_left)).radiance;
  if (left_radiance != nullptr) *left_radiance = left.radiance;
  if (disparity != nullptr) {
    disparity->create(rig_.height, rig_.width, CV_32F);
    const double fb = rig_.fx * rig_.baseline_m;
    for (int v = 0; v < rig_.height; ++v) {
      const float* z = left.depth.ptr<float>(v);
      float* d = disparity->ptr<float>(v);
      for (int u = 0; u < rig_.width; ++u) d[u] = z[u] > 0.0f ? static_cast<float>(fb / z[u]) : 0.0f;
    }
  }
}

}  // namespace pavemap
