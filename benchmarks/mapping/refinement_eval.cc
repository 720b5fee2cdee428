// Disparity error of SGBM (stereo's StereoMatcher) and of the mapping refinement against the
// true disparity of a synthetic flight (groundtruth/disparity/NNNNNN.png, x256); the
// refinement with radius 3 (it is off by default).
//   mapping_refinement_eval FLIGHT [FRAME ...]
#include <cmath>
#include <cstdio>
#include <opencv2/imgcodecs.hpp>
#include <string>

#include "io/flight_reader.h"
#include "mapping/disparity_refinement.h"
#include "stereo/stereo_matcher.h"

namespace {

void Report(const char* label, const cv::Mat& estimate, const cv::Mat& truth) {
  double sum = 0.0, sum_sq = 0.0;
  long n = 0;
  for (int v = 0; v < truth.rows; ++v) {
    for (int u = 0; u < truth.cols; ++u) {
      const float t = truth.at<float>(v, u), e = estimate.at<float>(v, u);
      if (t <= 0.f || e <= 0.f) continue;
      sum += e - t;
      sum_sq += (e - t) * (e - t);
      ++n;
    }
  }
  std::printf("  %-8s n %ld bias %+.4f px rms %.4f px\n", label, n, sum / n, std::sqrt(sum_sq / n));
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fprintf(stderr, "usage: %s FLIGHT [FRAME ...]\n", argv[0]);
    return 2;
  }
  pavemap::FlightReader reader(argv[1], pavemap::FlightReaderOptions{});
  const pavemap::StereoMatcher matcher(reader.rig(), pavemap::StereoOptions{});
  for (int k = 2; k < std::max(argc, 3); ++k) {
    const int index = argc > 2 ? std::atoi(argv[k]) : 0;
    char name[64];
    std::snprintf(name, sizeof(name), "/groundtruth/disparity/%06d.png", index);
    const cv::Mat raw = cv::imread(std::string(argv[1]) + name, cv::IMREAD_UNCHANGED);
    if (raw.empty()) {
      std::fprintf(stderr, "%s%s: missing\n", argv[1], name);
      return 1;
    }
    cv::Mat truth;
    raw.convertTo(truth, CV_32F, 1.0 / 256.0);
    pavemap::StereoFrame frame;
    reader.LoadFrame(index, &frame);
    const pavemap::FrameStereo stereo = matcher.Compute(frame.left_gray, frame.right_gray);
    std::printf("frame %d\n", index);
    Report("sgbm", stereo.disparity, truth);
    // The refinement is off by default (radius 0); measure it switched on.
    pavemap::DisparityRefinementOptions refinement;
    refinement.radius = 3;
    const cv::Mat refined = pavemap::RefineDisparity(frame.left_gray, frame.right_gray,
                                                     stereo.disparity, refinement);
    Report("refined", refined, truth);
  }
  return 0;
}
