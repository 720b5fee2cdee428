#pragma once

// The frames' ground normals n_k for the VO and the BA: the stereo module's per-frame plane
// fit (StereoMatcher::ComputeGroundPlane), which neither src/vo nor src/ba may include.

#include <opencv2/core/mat.hpp>

#include <functional>
#include <string>

#include "ba/sparse_map.h"
#include "pipelines/pipeline_config.h"

namespace pavemap {

class StereoMatcher;
struct GroundPlane;

// The VO's and the BA's record of a fitted plane (measured; valid as the fit says).
FrameGroundNormal GroundFromPlane(const GroundPlane& plane);

// n_k of one rectified gray pair. Thread-safe (ComputeGroundPlane is const).
FrameGroundNormal MeasureGround(const StereoMatcher& matcher, const cv::Mat& left_gray,
                                const cv::Mat& right_gray);

// For BaRunOptions::measure_ground: loads frame `frame_index` of the flight (its position in
// the frame list; one load at a time, FlightReader being single-threaded) and measures its
// ground with `config`'s stereo options, as the VO would have. Thread-safe. A frame that
// cannot be read gets an invalid ground. Throws InputError for a bad flight directory.
std::function<FrameGroundNormal(int frame_index)> FlightGroundMeasurer(
    const std::string& flight_dir, const PipelineConfig& config);

}  // namespace pavemap
