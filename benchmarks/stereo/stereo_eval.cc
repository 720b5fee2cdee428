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
#include <filesystem>
#include <nlohmann/json.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "core/timer.h"
#include "io/flight_reader.h"
#include "stereo/stereo_io.h"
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

// Stereo options of every mode: the defaults with the `--set key=value` pairs of the command
// line applied (values parsed as JSON, e.g. --set ransac_confidence=0.999999).
StereoOptions& BaseOptions() {
  static StereoOptions options;
  return options;
}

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
  std::printf("| altitude (m) | true disparity (px) | valid %% | disparity MAE (px) | median |err| (px) | bad-0.5 %% | normal map median err (deg) | n_k fast+refined median / p90 (deg) | n_k fast, no refinement | n_k full-res + refined | n_k full-res, no refinement | n_k full-res metric SVD | WLS: disparity MAE / normal map err |\n");
  std::printf("|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
  for (double distance : distances) {
    std::mt19937 random(static_cast<unsigned>(100 * distance));
    std::uniform_real_distribution<double> tilt(-15.0, 15.0);
    std::vector<double> valid, mae, median_error, bad, normal_map, wls_mae, wls_normal_map;
    NormalErrors errors;
    for (int f = 0; f < frames; ++f) {
      const Eigen::Vector3d normal = testing::TiltedNormal(tilt(random), tilt(random));
      const testing::PlanePair pair =
          testing::RenderPlanePair(rig, normal, distance, 1000 + f, noise);
      StereoOptions options = BaseOptions();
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
      {
        // The same with opencv_contrib's WLS filter.
        StereoOptions wls_options = options;
        wls_options.wls_filter = true;
        const StereoMatcher wls(rig, wls_options);
        const FrameStereo filtered = wls.Compute(pair.left, pair.right, outputs);
        std::vector<double> wls_errors, wls_angles;
        for (int v = 0; v < rig.height; ++v) {
          for (int u = 0; u < rig.width; ++u) {
            const float d = filtered.disparity.at<float>(v, u);
            if (d > 0.0f) wls_errors.push_back(std::abs(d - pair.true_disparity.at<float>(v, u)));
            const cv::Vec3f n = filtered.normals.at<cv::Vec3f>(v, u);
            if (n != cv::Vec3f(0, 0, 0)) {
              wls_angles.push_back(testing::AngleDeg(Eigen::Vector3d(n[0], n[1], n[2]), normal));
            }
          }
        }
        wls_mae.push_back(Mean(wls_errors));
        wls_normal_map.push_back(Median(wls_angles));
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
    std::printf("| %.1f | %.2f | %.1f | %.3f | %.3f | %.2f | %.2f | %.3f / %.3f | %.3f | %.3f | %.3f | %.3f | %.3f / %.2f |\n",
                distance, rig.DisparityFromDepth(distance), Mean(valid), Mean(mae),
                Mean(median_error), Mean(bad), Median(normal_map), Median(errors.fast_refined),
                Percentile(errors.fast_refined, 0.9), Median(errors.fast_raw),
                Median(errors.full_refined), Median(errors.full_raw), Median(errors.full_metric),
                Mean(wls_mae), Median(wls_normal_map));
    std::fflush(stdout);
  }
  return 0;
}

struct DisparityScore {
  double bad2 = 0.0;     // % of ground-truth pixels with |error| > 2 px or no estimate
  double mae = 0.0;      // mean |error| over ground-truth pixels with an estimate
  double density = 0.0;  // % of ground-truth pixels with an estimate
  double ms = 0.0;
};

DisparityScore Score(const cv::Mat& estimate, const cv::Mat& truth, double ms) {
  DisparityScore score;
  long total = 0, bad = 0, estimated = 0;
  double sum = 0.0;
  for (int v = 0; v < truth.rows; ++v) {
    for (int u = 0; u < truth.cols; ++u) {
      const float t = truth.at<float>(v, u);
      if (!(t > 0.0f)) continue;
      ++total;
      const float e = estimate.at<float>(v, u);
      if (!(e > 0.0f)) {
        ++bad;
        continue;
      }
      ++estimated;
      const double error = std::abs(e - t);
      sum += error;
      if (error > 2.0) ++bad;
    }
  }
  score.bad2 = 100.0 * bad / std::max(1L, total);
  score.mae = sum / std::max(1L, estimated);
  score.density = 100.0 * estimated / std::max(1L, total);
  score.ms = ms;
  return score;
}

cv::Mat FromRaw16(const cv::Mat& raw, int min_disparity) {
  cv::Mat out(raw.size(), CV_32F, cv::Scalar(0));
  for (int v = 0; v < raw.rows; ++v) {
    for (int u = 0; u < raw.cols; ++u) {
      const int16_t d = raw.at<int16_t>(v, u);
      if (d >= std::max(1, min_disparity * 16)) out.at<float>(v, u) = d / 16.0f;
    }
  }
  return out;
}

int RunMiddlebury(int argc, char** argv) {
  if (argc < 3) return 2;
  const std::string data = argv[2];
  struct Scene {
    std::string name, left, right, truth;
    double truth_scale;
  };
  const std::vector<Scene> scenes = {
      {"Aloe", data + "/middlebury_aloe/aloeL.jpg", data + "/middlebury_aloe/aloeR.jpg",
       data + "/middlebury_aloe/aloeGT.png", 1.0},
      {"Motorcycle", data + "/middlebury_motorcycle/motorcycle_left.png",
       data + "/middlebury_motorcycle/motorcycle_right.png",
       data + "/middlebury_motorcycle/disp_gt_x256.png", 1.0 / 256.0}};
  std::printf("| scene | method | bad-2.0 %% (invalid = bad) | MAE (px, estimated pixels) | density %% | time (ms) |\n");
  std::printf("|---|---|---|---|---|---|\n");
  for (const Scene& scene : scenes) {
    const cv::Mat left = cv::imread(scene.left, cv::IMREAD_GRAYSCALE);
    const cv::Mat right = cv::imread(scene.right, cv::IMREAD_GRAYSCALE);
    const cv::Mat raw_truth = cv::imread(scene.truth, cv::IMREAD_UNCHANGED);
    if (left.empty() || right.empty() || raw_truth.empty()) {
      std::fprintf(stderr, "%s: missing images\n", scene.name.c_str());
      return 1;
    }
    cv::Mat truth;
    raw_truth.convertTo(truth, CV_32F, scene.truth_scale);
    double max_truth = 0.0;
    cv::minMaxLoc(truth, nullptr, &max_truth);
    const int num_disparities = (static_cast<int>(max_truth) + 16) / 16 * 16;
    // OpenCV out of the box: StereoSGBM::create(0, numDisparities, 3) with its defaults
    // (P1 = P2 = 0, uniqueness 10, no speckle filter, MODE_SGBM); only the range is set.
    {
      Timer timer;
      cv::Ptr<cv::StereoSGBM> sgbm = cv::StereoSGBM::create(0, num_disparities, 3);
      cv::Mat raw;
      sgbm->compute(left, right, raw);
      const double ms = timer.ElapsedMs();
      const DisparityScore s = Score(FromRaw16(raw, 0), truth, ms);
      std::printf("| %s | OpenCV SGBM defaults | %.2f | %.3f | %.1f | %.0f |\n", scene.name.c_str(),
                  s.bad2, s.mae, s.density, s.ms);
    }
    // OpenCV's samples/cpp/stereo_match.cpp settings (block 3, P1/P2 = 8/32*cn*bs^2,
    // uniqueness 10, speckle 100/32, disp12MaxDiff 1).
    {
      Timer timer;
      cv::Ptr<cv::StereoSGBM> sgbm = cv::StereoSGBM::create(0, num_disparities, 3, 8 * 9, 32 * 9,
                                                            1, 63, 10, 100, 32);
      cv::Mat raw;
      sgbm->compute(left, right, raw);
      const double ms = timer.ElapsedMs();
      const DisparityScore s = Score(FromRaw16(raw, 0), truth, ms);
      std::printf("| %s | OpenCV stereo_match sample | %.2f | %.3f | %.1f | %.0f |\n",
                  scene.name.c_str(), s.bad2, s.mae, s.density, s.ms);
    }
    StereoRig rig;
    rig.width = left.cols;
    rig.height = left.rows;
    rig.cx = 0.5 * (left.cols - 1);
    rig.cy = 0.5 * (left.rows - 1);
    for (int variant = 0; variant < 4; ++variant) {
      StereoOptions options = BaseOptions();
      options.min_disparity = 0;
      options.num_disparities = num_disparities;
      std::string label = "pavemap defaults";
      if (variant == 1) {
        options.subpixel_iterations = 0;
        label = "pavemap, no sub-pixel refinement";
      } else if (variant == 2) {
        options.wls_filter = true;
        label = "pavemap + WLS filter";
      } else if (variant == 3) {
        options.mode = SgbmMode::kHh4;
        label = "pavemap, mode hh4";
      }
      const StereoMatcher matcher(rig, options);
      Timer timer;
      const cv::Mat disparity = matcher.ComputeDisparity(left, right);
      const double ms = timer.ElapsedMs();
      const DisparityScore s = Score(disparity, truth, ms);
      std::printf("| %s | %s | %.2f | %.3f | %.1f | %.0f |\n", scene.name.c_str(), label.c_str(),
                  s.bad2, s.mae, s.density, s.ms);
    }
    std::fflush(stdout);
  }
  return 0;
}

int RunPavement(int argc, char** argv) {
  if (argc < 3) return 2;
  const std::string data = argv[2];
  std::printf("| model | pairs | valid-pixel ratio (mean) | plane valid: full-res / fast path (sparse seed) | inlier ratio (mean, full-res) | plane RMS (mm, mean) | plane distance (m, mean) |\n");
  std::printf("|---|---|---|---|---|---|---|\n");
  for (const char* model : {"model1", "model2", "model3"}) {
    std::vector<double> valid_ratio, inliers, rms, distance;
    int pairs = 0, valid = 0, valid_fast = 0, sparse_fast = 0;
    for (int i = 1; i <= 30; ++i) {
      const std::string dir = data + "/real_pavement/" + model;
      if (!std::filesystem::exists(dir + "/L" + std::to_string(i) + ".png")) continue;
      const cv::Mat left = cv::imread(dir + "/L" + std::to_string(i) + ".png", cv::IMREAD_GRAYSCALE);
      const cv::Mat right = cv::imread(dir + "/R" + std::to_string(i) + ".png", cv::IMREAD_GRAYSCALE);
      if (left.empty() || right.empty()) continue;
      StereoRig rig;
      rig.width = left.cols;
      rig.height = left.rows;
      rig.fx = rig.fy = 695.0;
      rig.cx = 0.5 * (left.cols - 1);
      rig.cy = 0.5 * (left.rows - 1);
      rig.baseline_m = 0.1194;
      StereoOptions options = BaseOptions();
      options.min_depth_m = 0.5;
      options.max_depth_m = 1.1;
      const StereoMatcher matcher(rig, options);
      StereoOutputs outputs;
      const FrameStereo stereo = matcher.Compute(left, right, outputs);
      ++pairs;
      valid_ratio.push_back(stereo.valid_ratio);
      if (stereo.plane.valid) ++valid;
      const GroundPlane fast = matcher.ComputeGroundPlane(left, right);
      if (fast.valid) ++valid_fast;
      if (fast.valid && fast.seed == PlaneSeed::kSparse) ++sparse_fast;
      inliers.push_back(stereo.plane.inlier_ratio);
      rms.push_back(1e3 * stereo.plane.rms_m);
      distance.push_back(stereo.plane.distance_m);
    }
    std::printf("| %s | %d | %.3f | %d/%d / %d/%d (%d) | %.3f | %.2f | %.3f |\n", model, pairs,
                Mean(valid_ratio), valid, pairs, valid_fast, pairs, sparse_fast, Mean(inliers), Mean(rms),
                Mean(distance));
    std::fflush(stdout);
  }
  return 0;
}

// A `pavemap synth` flight: every frame with a true disparity map (groundtruth/disparity/).
int RunFlight(int argc, char** argv) {
  if (argc < 3) return 2;
  const std::string flight = argv[2];
  FlightReaderOptions reader_options;
  reader_options.keep_color = false;
  FlightReader reader(flight, reader_options);
  const StereoRig& rig = reader.rig();
  const StereoOptions options = BaseOptions();
  const StereoMatcher matcher(rig, options);
  StereoOptions truth_options = options;
  truth_options.plane_photometric_refinement = false;
  truth_options.plane_sample_stride = 1;
  truth_options.plane_downsample = 1;
  std::vector<double> mae, median_error, bad, valid, normal_map, nk_fast, nk_full, altitude;
  int frames = 0, fast_valid = 0, fast_sparse = 0;
  for (int i = 0; i < reader.num_frames(); ++i) {
    char name[64];
    std::snprintf(name, sizeof(name), "/groundtruth/disparity/%06d.png", i);
    if (!std::filesystem::exists(flight + name)) continue;
    StereoFrame frame;
    if (!reader.LoadFrame(i, &frame)) continue;
    const cv::Mat truth = ReadDisparityPng(flight + name);
    StereoOutputs outputs;
    outputs.normals = true;
    const FrameStereo stereo = matcher.Compute(frame.left_gray, frame.right_gray, outputs);
    const cv::Mat true_normals = NormalMapFromDisparity(truth, rig, options.normal_radius, 0.5);
    // The true n_k: the least-squares plane of the true disparity (road camber and grade
    // included), fitted the same way without the photometric step.
    const GroundPlane true_plane =
        FitGroundPlane(SampleDisparity(truth, 2), rig, truth_options, ValidRatio(truth));
    std::vector<double> errors, angles;
    int bad_count = 0;
    for (int v = 0; v < rig.height; ++v) {
      for (int u = 0; u < rig.width; ++u) {
        const float t = truth.at<float>(v, u), d = stereo.disparity.at<float>(v, u);
        if (t > 0.0f && d > 0.0f) {
          errors.push_back(std::abs(d - t));
          if (errors.back() > 0.5) ++bad_count;
        }
        const cv::Vec3f n = stereo.normals.at<cv::Vec3f>(v, u), m = true_normals.at<cv::Vec3f>(v, u);
        if (n != cv::Vec3f(0, 0, 0) && m != cv::Vec3f(0, 0, 0)) {
          angles.push_back(testing::AngleDeg(Eigen::Vector3d(n[0], n[1], n[2]),
                                             Eigen::Vector3d(m[0], m[1], m[2])));
        }
      }
    }
    ++frames;
    mae.push_back(Mean(errors));
    median_error.push_back(Median(errors));
    bad.push_back(100.0 * bad_count / std::max<size_t>(1, errors.size()));
    valid.push_back(100.0 * stereo.valid_ratio);
    normal_map.push_back(Median(angles));
    altitude.push_back(true_plane.distance_m);
    const GroundPlane fast = matcher.ComputeGroundPlane(frame.left_gray, frame.right_gray);
    if (fast.valid) ++fast_valid;
    if (fast.valid && fast.seed == PlaneSeed::kSparse) ++fast_sparse;
    nk_fast.push_back(fast.valid ? testing::AngleDeg(fast.normal_in_cam, true_plane.normal_in_cam) : 90.0);
    nk_full.push_back(stereo.plane.valid
                          ? testing::AngleDeg(stereo.plane.normal_in_cam, true_plane.normal_in_cam)
                          : 90.0);
  }
  std::printf("| flight | frames with truth | plane distance (m, mean) | valid %% | disparity MAE (px) | median |err| (px) | bad-0.5 %% | normal map median err vs true-disparity normals (deg) | n_k fast median / max (deg) | fast valid (sparse seed) | n_k full-res median (deg) |\n");
  std::printf("|---|---|---|---|---|---|---|---|---|---|---|\n");
  std::printf("| %s | %d | %.2f | %.1f | %.3f | %.3f | %.2f | %.2f | %.3f / %.3f | %d/%d (%d) | %.3f |\n",
              std::filesystem::path(flight).filename().c_str(), frames, Mean(altitude), Mean(valid),
              Mean(mae), Mean(median_error), Mean(bad), Median(normal_map), Median(nk_fast),
              Percentile(nk_fast, 1.0), fast_valid, frames, fast_sparse, Median(nk_full));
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
  // Strip the --set pairs so that each mode sees only its own arguments.
  nlohmann::json overrides = nlohmann::json::object();
  int kept = 1;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg == "--set" && i + 1 < argc) {
      const std::string pair = argv[++i];
      const size_t eq = pair.find('=');
      if (eq == std::string::npos) return 2;
      overrides[pair.substr(0, eq)] = nlohmann::json::parse(pair.substr(eq + 1));
    } else {
      argv[kept++] = argv[i];
    }
  }
  argc = kept;
  pavemap::StereoOptionsFromJson(overrides, "--set", &pavemap::BaseOptions());
  pavemap::BaseOptions().Check();
  if (mode == "synth") return pavemap::RunSynth(argc, argv);
  if (mode == "middlebury") return pavemap::RunMiddlebury(argc, argv);
  if (mode == "pavement") return pavemap::RunPavement(argc, argv);
  if (mode == "flight") return pavemap::RunFlight(argc, argv);
  std::fprintf(stderr, "unknown mode %s\n", mode.c_str());
  return 2;
}
