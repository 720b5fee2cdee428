// Accuracy evaluation of the stereo stage (results/stereo.md, run by scripts/benchmark_stereo.sh).
//
//   stereo_eval synth [--distances 3,5,7] [--frames N]   rendered planes with known truth
//   stereo_eval middlebury DATA_DIR                      Aloe + Motorcycle: bad-2.0 and MAE
//   stereo_eval pavement DATA_DIR                        real pavement pairs: validity, plane RMS
//
// Prints Markdown tables on stdout.

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "core/timer.h"
#include "stereo/ground_plane.h"
#include "stereo/plane_pair_renderer.h"
#include "stereo/stereo_matcher.h"

namespace pavemap {
namespace {

double Median(std::vector<double> values) {
  if (values.empty()) return NAN;
  std::nth_element(values.begin(), values.begin() + values.size() / 2, values.end());
  return values[values.size() / 2];
}
double Mean(const std::vector<double>& values) {
  double sum = 0.0;
  for (double v : values) sum += v;
  return values.empty() ? NAN : sum / values.size();
}
double Percentile(std::vector<double> values, double p) {
  if (values.empty()) return NAN;
  std::sort(values.begin(), values.end());
  return values[std::min(values.size() - 1, static_cast<size_t>(p * values.size()))];
}

std::vector<double> ParseList(const std::string& text) {
  std::vector<double> values;
  std::stringstream stream(text);
  std::string item;
  while (std::getline(stream, item, ',')) values.push_back(std::stod(item));
  return values;
}

struct NormalErrors {
  std::vector<double> fast_refined, fast_raw, full_refined, full_raw, full_metric;
};

int RunSynth(int argc, char** argv) {
  std::vector<double> distances = {3.0, 5.0, 7.0};
  int frames = 10;
  double noise = 1.0;
  for (int i = 2; i + 1 < argc; i += 2) {
    const std::string key = argv[i];
    if (key == "--distances") distances = ParseList(argv[i + 1]);
    if (key == "--frames") frames = std::atoi(argv[i + 1]);
    if (key == "--noise") noise = std::atof(argv[i + 1]);
  }
  const StereoRig rig;
  std::printf("Rendered textured planes, %dx%d, fx %.0f px, baseline %.2f m, image noise sigma %.1f"
              " gray levels, tilts uniform in +-15 deg about x and y, %d frames per distance.\n\n",
              rig.width, rig.height, rig.fx, rig.baseline_m, noise, frames);
  std::printf("| altitude (m) | true disparity (px) | valid %% | disparity MAE (px) | median |err| (px) | bad-0.5 %% | normal map median err (deg) | n_k fast+refined median / p90 (deg) | n_k fast, no refinement | n_k full-res + refined | n_k full-res, no refinement | n_k full-res metric SVD |\n");
  std::printf("|---|---|---|---|---|---|---|---|---|---|---|---|\n");
  for (double distance : distances) {
    std::mt19937 random(static_cast<unsigned>(100 * distance));
    std::uniform_real_distribution<double> tilt(-15.0, 15.0);
    std::vector<double> valid, mae, median_error, bad, normal_map;
    NormalErrors errors;
    for (int f = 0; f < frames; ++f) {
      const Eigen::Vector3d normal = testing::TiltedNormal(tilt(random), tilt(random));
      const testing::PlanePair pair =
          testing::RenderPlanePair(rig, normal, distance, 1000 + f, noise);
      StereoOptions options;
      StereoOutputs outputs;
      outputs.normals = true;
      const StereoMatcher matcher(rig, options);
      const FrameStereo stereo = matcher.Compute(pair.left, pair.right, outputs);
      std::vector<double> abs_errors;
      int bad_count = 0;
      for (int v = 0; v < rig.height; ++v) {
        for (int u = 0; u < rig.width; ++u) {
          const float d = stereo.disparity.at<float>(v, u);
          if (d <= 0.0f) continue;
          const double e = std::abs(d - pair.true_disparity.at<float>(v, u));
          abs_errors.push_back(e);
          if (e > 0.5) ++bad_count;
        }
      }
      std::vector<double> angles;
      for (int v = 0; v < rig.height; ++v) {
        for (int u = 0; u < rig.width; ++u) {
          const cv::Vec3f n = stereo.normals.at<cv::Vec3f>(v, u);
          if (n == cv::Vec3f(0, 0, 0)) continue;
          angles.push_back(testing::AngleDeg(Eigen::Vector3d(n[0], n[1], n[2]), normal));
        }
      }
      valid.push_back(100.0 * stereo.valid_ratio);
      mae.push_back(Mean(abs_errors));
      median_error.push_back(Median(abs_errors));
      bad.push_back(100.0 * bad_count / std::max<size_t>(1, abs_errors.size()));
      normal_map.push_back(Median(angles));
      const auto angle = [&](const GroundPlane& plane) {
        return plane.valid ? testing::AngleDeg(plane.normal_in_cam, normal) : 90.0;
      };
      errors.fast_refined.push_back(angle(matcher.ComputeGroundPlane(pair.left, pair.right)));
      errors.full_refined.push_back(angle(stereo.plane));
      StereoOptions raw_options = options;
      raw_options.plane_photometric_refinement = false;
      const StereoMatcher raw(rig, raw_options);
      errors.fast_raw.push_back(angle(raw.ComputeGroundPlane(pair.left, pair.right)));
      errors.full_raw.push_back(angle(raw.Compute(pair.left, pair.right).plane));
      raw_options.plane_space = PlaneFitSpace::kMetric;
      raw_options.ransac_threshold = 0.05 * distance * distance / 3.0;
      const StereoMatcher metric(rig, raw_options);
      errors.full_metric.push_back(angle(metric.Compute(pair.left, pair.right).plane));
    }
    std::printf("| %.1f | %.2f | %.1f | %.3f | %.3f | %.2f | %.2f | %.3f / %.3f | %.3f | %.3f | %.3f | %.3f |\n",
                distance, rig.DisparityFromDepth(distance), Mean(valid), Mean(mae),
                Mean(median_error), Mean(bad), Median(normal_map), Median(errors.fast_refined),
                Percentile(errors.fast_refined, 0.9), Median(errors.fast_raw),
                Median(errors.full_refined), Median(errors.full_raw), Median(errors.full_metric));
    std::fflush(stdout);
  }
  return 0;
}

}  // namespace
}  // namespace pavemap

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fprintf(stderr, "usage: stereo_eval synth|middlebury|pavement ...\n");
    return 2;
  }
  const std::string mode = argv[1];
  if (mode == "synth") return pavemap::RunSynth(argc, argv);
  std::fprintf(stderr, "unknown mode %s\n", mode.c_str());
  return 2;
}
