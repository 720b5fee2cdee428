#include "pipelines/ground_measurer.h"

#include <memory>
#include <mutex>

#include "io/flight_reader.h"
#include "stereo/ground_plane.h"
#include "stereo/stereo_matcher.h"

namespace pavemap {

FrameGroundNormal MeasureGround(const StereoMatcher& matcher, const cv::Mat& left_gray,
                                const cv::Mat& right_gray) {
  return GroundFromPlane(matcher.ComputeGroundPlane(left_gray, right_gray));
}

FrameGroundNormal GroundFromPlane(const GroundPlane& plane) {
  FrameGroundNormal ground;
  ground.normal_in_cam = plane.normal_in_cam;
  ground.distance_m = plane.distance_m;
  ground.valid = plane.valid;
  ground.measured = true;
  return ground;
}

std::function<FrameGroundNormal(int frame_index)> FlightGroundMeasurer(
    const std::string& flight_dir, const PipelineConfig& config) {
  struct State {
    State(const std::string& dir, const FlightReaderOptions& input, const StereoOptions& stereo)
        : reader(dir, input), matcher(reader.rig(), stereo) {}
    std::mutex load_mutex;  // FlightReader::LoadFrame is not thread-safe
    FlightReader reader;
    const StereoMatcher matcher;
  };
  FlightReaderOptions input = config.input;
  input.keep_color = false;  // the plane fit reads the gray pair
  auto state = std::make_shared<State>(flight_dir, input, config.stereo);
  return [state](int frame_index) {
    StereoFrame frame;
    bool loaded = false;
    {
      const std::lock_guard<std::mutex> lock(state->load_mutex);
      loaded = frame_index >= 0 && frame_index < state->reader.num_frames() &&
               state->reader.LoadFrame(frame_index, &frame);
    }
    if (!loaded) return FrameGroundNormal();  // measured, invalid
    return MeasureGround(state->matcher, frame.left_gray, frame.right_gray);
  };
}

}  // namespace pavemap
