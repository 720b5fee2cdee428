// Sub-pixel bias of the feature stereo matcher against a rendered flight's true disparity.
//
//   stereo_subpixel_eval FLIGHT [NUM_FRAMES] [--cancel | --no-cancel] [--parabola | --gaussian]
//                        [--direct [--blur SIGMA_PX]] [--first FRAME]
//
// --direct: the direct sub-pixel alignment instead of the peak fit (StereoMatchOptions::
// direct_subpixel_alignment), its smoothing --blur (default the option's, 0.7); --first: start
// at that frame (frames FIRST, FIRST + 10, ...). Matches the features of every 10th frame (the
// frames with groundtruth/disparity/NNNNNN.png, true disparity x 256) without a prior, and
// prints the mean signed error of u_left - u_right
// against the truth: overall, by the fractional part of the true disparity at the feature's
// pyramid level (pixel locking shows as a sign change across .5), and by octave.
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <opencv2/imgcodecs.hpp>
#include <string>
#include <vector>

#include "features/orb_extractor.h"
#include "features/stereo_matcher.h"
#include "io/calibration.h"

namespace {

// How the sub-pixel disparity is estimated, for the result line.
std::string MethodName(const pavemap::StereoMatchOptions& options) {
  if (options.direct_subpixel_alignment) return "direct alignment";
  const std::string fit = options.gaussian_subpixel_fit ? "gaussian fit" : "parabola fit";
  return options.cancel_subpixel_bias ? fit + ", cancelled" : fit;
}

struct Accumulator {
  double sum = 0.0;
  double sum_squares = 0.0;
  long count = 0;
  void Add(double error) {
    sum += error;
    sum_squares += error * error;
    ++count;
  }
  double Mean() const { return count > 0 ? sum / count : 0.0; }
  double Rms() const { return count > 0 ? std::sqrt(sum_squares / count) : 0.0; }
};

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fprintf(stderr,
                 "usage: %s FLIGHT [NUM_FRAMES] [--cancel | --no-cancel]"
                 " [--parabola | --gaussian] [--direct [--blur SIGMA_PX]] [--first FRAME]\n",
                 argv[0]);
    return 2;
  }
  const std::string flight = argv[1];
  const int num_frames = argc > 2 && argv[2][0] != '-' ? std::atoi(argv[2]) : 20;
  pavemap::StereoMatchOptions options;
  int first_frame = 0;  // frames first_frame, first_frame + 10, ... (the truth is every 10th)
  for (int i = 2; i < argc; ++i) {
    if (std::strcmp(argv[i], "--cancel") == 0) options.cancel_subpixel_bias = true;
    if (std::strcmp(argv[i], "--no-cancel") == 0) options.cancel_subpixel_bias = false;
    if (std::strcmp(argv[i], "--parabola") == 0) options.gaussian_subpixel_fit = false;
    if (std::strcmp(argv[i], "--gaussian") == 0) options.gaussian_subpixel_fit = true;
    if (std::strcmp(argv[i], "--direct") == 0) options.direct_subpixel_alignment = true;
    if (std::strcmp(argv[i], "--blur") == 0 && i + 1 < argc) {
      options.direct_alignment_blur_px = std::atof(argv[i + 1]);
    }
    if (std::strcmp(argv[i], "--first") == 0 && i + 1 < argc) first_frame = std::atoi(argv[i + 1]);
  }
  const pavemap::Calibration calibration =
      pavemap::ReadCalibrationJson(flight + "/calibration.json");
  const pavemap::FeatureOptions feature_options;
  const pavemap::OrbExtractor extractor(feature_options);
  Accumulator overall;
  std::vector<Accumulator> by_fraction(10);
  std::vector<Accumulator> by_octave(feature_options.num_levels);
  double true_disparity_sum = 0.0;
  for (int k = 0; k < num_frames; ++k) {
    char name[32];
    std::snprintf(name, sizeof name, "%06d.png", first_frame + 10 * k);
    const cv::Mat left = cv::imread(flight + "/left/" + name, cv::IMREAD_GRAYSCALE);
    const cv::Mat right = cv::imread(flight + "/right/" + name, cv::IMREAD_GRAYSCALE);
    const cv::Mat truth =
        cv::imread(flight + "/groundtruth/disparity/" + name, cv::IMREAD_UNCHANGED);
    if (left.empty() || right.empty() || truth.type() != CV_16UC1) {
      std::fprintf(stderr, "%s: frame %s or its true disparity is missing\n", flight.c_str(), name);
      return 1;
    }
    pavemap::FeatureSet left_features;
    pavemap::FeatureSet right_features;
    extractor.Extract(left, &left_features);
    extractor.Extract(right, &right_features);
    std::vector<float> u_right;
    pavemap::MatchStereo(left_features, right_features, cv::Mat(), calibration.rig, options,
                         &u_right);
    for (int i = 0; i < left_features.size(); ++i) {
      if (u_right[i] < 0) continue;
      const cv::KeyPoint& keypoint = left_features.keypoints[i];
      const uint16_t coded = truth.at<uint16_t>(cvRound(keypoint.pt.y), cvRound(keypoint.pt.x));
      if (coded == 0) continue;
      const double true_disparity = coded / 256.0;
      const double error = keypoint.pt.x - u_right[i] - true_disparity;
      if (std::fabs(error) > 1.0) continue;  // a wrong match, not a sub-pixel error
      overall.Add(error);
      true_disparity_sum += true_disparity;
      const double at_level = true_disparity / left_features.level_pixel_scale[keypoint.octave][0];
      const int bin = std::min(9, static_cast<int>(10.0 * (at_level - std::floor(at_level))));
      by_fraction[bin].Add(error);
      by_octave[keypoint.octave].Add(error);
    }
  }
  const double mean_disparity = overall.count > 0 ? true_disparity_sum / overall.count : 0.0;
  std::printf(
      "%s (%s): %ld matches, mean true disparity %.3f px, "
      "mean error %+.4f px (%+.4f %% of the disparity), rms %.4f px\n",
      flight.c_str(), MethodName(options).c_str(), overall.count, mean_disparity, overall.Mean(), 100.0 * overall.Mean() / mean_disparity,
      overall.Rms());
  for (int bin = 0; bin < 10; ++bin) {
    std::printf("  fractional part [%.1f, %.1f): %6ld matches, mean %+.4f, rms %.4f\n", bin / 10.0,
                (bin + 1) / 10.0, by_fraction[bin].count, by_fraction[bin].Mean(),
                by_fraction[bin].Rms());
  }
  for (size_t octave = 0; octave < by_octave.size(); ++octave) {
    std::printf("  octave %zu: %6ld matches, mean %+.4f, rms %.4f\n", octave,
                by_octave[octave].count, by_octave[octave].Mean(), by_octave[octave].Rms());
  }
  return 0;
}
