#include "vo/run_vo.h"

#include <glog/logging.h>

#include <algorithm>
#include <cmath>
#include <condition_variable>
#include <deque>
#include <exception>
#include <map>
#include <memory>
#include <mutex>
#include <ostream>
#include <nlohmann/json.hpp>
#include <opencv2/core/utility.hpp>
#include <pthread.h>
#include <stdexcept>
#include <thread>
#include <vector>

#include "ba/sparse_map_io.h"
#include "core/progress.h"
#include "core/timer.h"
#include "io/atomic_write.h"
#include "io/trajectory_io.h"

namespace pavemap {
namespace {

// One frame as the VO receives it.
struct PreparedFrame {
  VoFrameInput input;
  bool loaded = false;       // false: unreadable (skip policy), fed to the VO as a black frame
  std::exception_ptr error;  // LoadFrame (strict policy) or the preprocessor threw
};

// How the frames get their ground normal (RunVo's `measure_ground`).
struct GroundPolicy {
  const VoGroundMeasurer* measure = nullptr;  // null: no measurer, grounds stay invalid
  bool every_frame = false;                   // false: keyframes only, after Track
};

// Frame i as the VO receives it, from the result of FlightReader::LoadFrame: the preprocessor
// (and, when every frame is measured, the ground measurer) has run on it and, with a
// `front_end` (the prefetching path), so have the feature extraction and stereo matching,
// which depend on the frame's images and disparity alone.
// The same function serves the sequential and the prefetching paths, so both feed the VO the
// same inputs.
PreparedFrame FinishFrame(const FlightReader& reader, int i, bool loaded,
                          const StereoFrame& frame, const VoFramePreprocessor& preprocess,
                          const GroundPolicy& ground, const cv::Mat& black,
                          const VoFrontEnd* front_end) {
  PreparedFrame prepared;
  prepared.loaded = loaded;
  VoFrameInput& input = prepared.input;
  input.frame_index = reader.frames()[i].index;
  input.timestamp_s = reader.frames()[i].timestamp_s;
  if (loaded) {
    input.left_gray = frame.left_gray;
    input.right_gray = frame.right_gray;
    if (preprocess) preprocess(frame, &input);
    if (ground.measure != nullptr && ground.every_frame) {
      input.ground = (*ground.measure)(frame.left_gray, frame.right_gray);
    } else if (ground.measure != nullptr) {
      input.ground = FrameGroundNormal();
      input.ground.measured = false;
    }
  } else {
    // A frame that could not be read is an untracked frame: the VO records it in a gap and
    // bridges it like a blacked-out frame.
    input.left_gray = black;
    input.right_gray = black;
  }
  if (front_end) {
    // On this worker thread alone (the other workers and the tracking thread use the cores).
    input.features =
        std::make_shared<const VoFrameFeatures>(front_end->Compute(input, /*parallel=*/false));
  }
  return prepared;
}

// Loads and preprocesses frames 0 .. num_frames-1 and computes their front end (features and
// stereo matches) on worker threads, at most `window` frames ahead of the consumer, which
// takes them strictly in order. LoadFrame is called in frame
// order (one at a time: FlightReader records warnings), so its warnings come out in the same
// order as in a sequential run; the preprocessing of several frames overlaps. An exception is
// handed to the consumer with the frame that raised it, so the frames before it are tracked
// exactly as in a sequential run.
class FramePrefetcher {
 public:
  FramePrefetcher(FlightReader* reader, int num_frames, const VoFramePreprocessor& preprocess,
                  const GroundPolicy& ground, const cv::Mat& black, const VoFrontEnd& front_end,
                  int num_threads)
      : reader_(reader),
        num_frames_(num_frames),
        preprocess_(preprocess),
        ground_(ground),
        black_(black),
        front_end_(front_end),
        window_(2 * num_threads + 2) {
    for (int t = 0; t < num_threads; ++t) threads_.emplace_back([this] { Work(); });
  }

  ~FramePrefetcher() {
    {
      const std::lock_guard<std::mutex> lock(mutex_);
      stop_ = true;
    }
    space_.notify_all();
    for (std::thread& thread : threads_) thread.join();
  }

  FramePrefetcher(const FramePrefetcher&) = delete;
  FramePrefetcher& operator=(const FramePrefetcher&) = delete;

  // Blocks until frame i (the next one in order) is ready.
  PreparedFrame Take(int i) {
    std::unique_lock<std::mutex> lock(mutex_);
    ready_.wait(lock, [&] { return done_.count(i) > 0; });
    PreparedFrame frame = std::move(done_[i]);
    done_.erase(i);
    consumed_ = i + 1;
    lock.unlock();
    space_.notify_all();
    return frame;
  }

 private:
  void Work() {
    pthread_setname_np(pthread_self(), "vo-prefetch");  // for profilers and top -H
    for (;;) {
      // Claiming and loading happen under load_mutex_, so frames are loaded in order.
      std::unique_lock<std::mutex> load(load_mutex_);
      int i = 0;
      {
        std::unique_lock<std::mutex> lock(mutex_);
        space_.wait(lock, [&] {
          return stop_ || next_ >= num_frames_ || next_ < consumed_ + window_;
        });
        if (stop_ || next_ >= num_frames_) return;
        i = next_++;
      }
      PreparedFrame frame;
      try {
        StereoFrame loaded_frame;
        const bool loaded = reader_->LoadFrame(i, &loaded_frame);
        load.unlock();
        frame = FinishFrame(*reader_, i, loaded, loaded_frame, preprocess_, ground_, black_,
                            &front_end_);
      } catch (...) {
        frame.error = std::current_exception();
      }
      {
        const std::lock_guard<std::mutex> lock(mutex_);
        done_[i] = std::move(frame);
      }
      ready_.notify_all();
    }
  }

  FlightReader* reader_;
  const int num_frames_;
  const VoFramePreprocessor& preprocess_;
  const GroundPolicy ground_;
  const cv::Mat black_;
  const VoFrontEnd& front_end_;
  const int window_;
  std::mutex load_mutex_;
  std::mutex mutex_;  // guards the members below
  std::condition_variable ready_;  // a frame was added to done_
  std::condition_variable space_;  // the consumer took a frame, or stop_
  std::map<int, PreparedFrame> done_;
  int next_ = 0;      // next frame to claim
  int consumed_ = 0;  // frames taken by the consumer
  bool stop_ = false;
  std::vector<std::thread> threads_;
};

// The keyframes' ground normals when only they are measured: on a thread of its own, so the
// tracking does not wait for them (`background`), or at once in Add. Finish hands them over
// in the order they were added, for StereoOdometry::SetGround.
class KeyframeGroundQueue {
 public:
  KeyframeGroundQueue(const VoGroundMeasurer& measure, bool background) : measure_(measure) {
    if (background) thread_ = std::thread([this] { Work(); });
  }

  ~KeyframeGroundQueue() { Stop(); }

  KeyframeGroundQueue(const KeyframeGroundQueue&) = delete;
  KeyframeGroundQueue& operator=(const KeyframeGroundQueue&) = delete;

  void Add(int frame_index, const cv::Mat& left_gray, const cv::Mat& right_gray) {
    if (!thread_.joinable()) {
      results_.emplace_back(frame_index, Measure(left_gray, right_gray));
      return;
    }
    {
      const std::lock_guard<std::mutex> lock(mutex_);
      jobs_.push_back({frame_index, left_gray, right_gray});
    }
    added_.notify_one();
  }

  // Waits for every measurement. Rethrows the first exception of the measurer.
  std::vector<std::pair<int, FrameGroundNormal>> Finish() {
    Stop();
    if (error_) std::rethrow_exception(error_);
    return std::move(results_);
  }

 private:
  struct Job {
    int frame_index = 0;
    cv::Mat left_gray;  // shares the frame's pixels (the VO does not write them)
    cv::Mat right_gray;
  };

  FrameGroundNormal Measure(const cv::Mat& left_gray, const cv::Mat& right_gray) const {
    FrameGroundNormal ground = measure_(left_gray, right_gray);
    ground.measured = true;
    return ground;
  }

  void Work() {
    pthread_setname_np(pthread_self(), "vo-ground");  // for profilers and top -H
    for (;;) {
      Job job;
      {
        std::unique_lock<std::mutex> lock(mutex_);
        added_.wait(lock, [&] { return stop_ || !jobs_.empty(); });
        if (jobs_.empty()) return;  // stop_, and nothing left
        job = std::move(jobs_.front());
        jobs_.pop_front();
      }
      if (error_) continue;  // after a failure only drain the queue
      try {
        results_.emplace_back(job.frame_index, Measure(job.left_gray, job.right_gray));
      } catch (...) {
        error_ = std::current_exception();
      }
    }
  }

  void Stop() {
    if (!thread_.joinable()) return;
    {
      const std::lock_guard<std::mutex> lock(mutex_);
      stop_ = true;
    }
    added_.notify_one();
    thread_.join();
  }

  const VoGroundMeasurer& measure_;
  std::thread thread_;
  std::mutex mutex_;  // guards jobs_ and stop_
  std::condition_variable added_;
  std::deque<Job> jobs_;
  bool stop_ = false;
  // Written by the worker alone, read after it is joined.
  std::vector<std::pair<int, FrameGroundNormal>> results_;
  std::exception_ptr error_;
};

}  // namespace

void VoRunOptions::Check() const {
  if (flight_dir.empty()) throw std::invalid_argument("field 'flight_dir': expected a directory");
  if (output_dir.empty()) throw std::invalid_argument("field 'output_dir': expected a directory");
  if (max_frames < 0) throw std::invalid_argument("field 'max_frames': expected >= 0");
  if (prefetch_threads < -1) {
    throw std::invalid_argument("field 'prefetch_threads': expected -1 (none), 0 (auto) or > 0");
  }
  input.Check();
  vo.Check();
  spill.Check();
}

VoRunSummary RunVo(const VoRunOptions& options, const VoFramePreprocessor& preprocess,
                   const VoGroundMeasurer& measure_ground) {
  options.Check();
  Timer timer;
  // The VO needs the gray pair only: no colour copy of each left image.
  FlightReaderOptions input = options.input;
  input.keep_color = false;
  FlightReader reader(options.flight_dir, input);
  VoRunSummary summary;
  summary.num_frames = reader.num_frames();
  if (options.max_frames > 0) summary.num_frames = std::min(summary.num_frames, options.max_frames);
  CreateDirectories(options.output_dir);
  if (options.verbose) {
    LOG(INFO) << "vo: " << options.flight_dir << ", " << summary.num_frames << " frames, λ = "
              << options.vo.normal_weight;
  }

  StereoOdometry odometry(reader.rig(), options.vo, options.spill);
  odometry.Reserve(summary.num_frames);
  const VoFrontEnd front_end(reader.rig(), options.vo);
  ProgressReporter progress("vo", summary.num_frames);
  const cv::Mat black(reader.rig().height, reader.rig().width, CV_8UC1, cv::Scalar(0));
  int num_prefetch = options.prefetch_threads;
  if (num_prefetch == 0) num_prefetch = cv::getNumThreads() > 1 ? cv::getNumThreads() : -1;
  GroundPolicy ground;
  if (measure_ground) ground.measure = &measure_ground;
  // The pose optimisation reads a frame's ground only with the factor (pose_optimizer.cc);
  // otherwise the VO needs only the keyframes' (for n_w): ~9 ms a frame saved on 6 of 7.
  ground.every_frame = options.vo.normal_weight > 0.0;
  std::unique_ptr<KeyframeGroundQueue> keyframe_grounds;
  if (ground.measure != nullptr && !ground.every_frame) {
    keyframe_grounds = std::make_unique<KeyframeGroundQueue>(measure_ground, num_prefetch > 0);
  }
  {
    std::unique_ptr<FramePrefetcher> prefetcher;
    if (num_prefetch > 0 && summary.num_frames > 1) {
      prefetcher = std::make_unique<FramePrefetcher>(&reader, summary.num_frames, preprocess,
                                                     ground, black, front_end, num_prefetch);
    }
    for (int i = 0; i < summary.num_frames; ++i) {
      PreparedFrame frame;
      if (prefetcher) {
        frame = prefetcher->Take(i);
      } else {
        StereoFrame loaded_frame;
        const bool loaded = reader.LoadFrame(i, &loaded_frame);
        // Track extracts the features itself, both images side by side.
        frame = FinishFrame(reader, i, loaded, loaded_frame, preprocess, ground, black,
                            nullptr);
      }
      if (frame.error) std::rethrow_exception(frame.error);  // ~FramePrefetcher joins first
      if (frame.loaded) ++summary.num_loaded;
      odometry.Track(frame.input);
      const std::vector<VoFrameStats>& tracked = odometry.report().frames;
      if (keyframe_grounds && frame.loaded && !tracked.empty() && tracked.back().keyframe &&
          tracked.back().frame_index == frame.input.frame_index) {
        keyframe_grounds->Add(frame.input.frame_index, frame.input.left_gray,
                              frame.input.right_gray);
      }
      if (options.verbose) progress.Update(i + 1);
    }
  }  // the prefetch threads are joined here, before the reader's warnings are read
  if (keyframe_grounds) {
    for (const auto& [frame_index, measured] : keyframe_grounds->Finish()) {
      odometry.SetGround(frame_index, measured);
    }
  }
  if (options.verbose) progress.Finish();

  // Streamed from the tracker's records: the map's observations are never all in memory.
  const StereoOdometry::MapCounts map_counts =
      odometry.WriteMap(options.output_dir + "/" + kSparseMapFileName);
  WriteTumTrajectory(options.output_dir + "/trajectory.tum", odometry.Trajectory());
  WriteTumTrajectory(options.output_dir + "/keyframes.tum", odometry.KeyframeTrajectory());
  const VoReport& report = odometry.report();
  summary.num_tracked = static_cast<int>(map_counts.frames);
  summary.num_keyframes = report.num_keyframes;
  summary.num_gaps = static_cast<int>(report.gaps.size());
  summary.seconds = timer.ElapsedSeconds();

  nlohmann::ordered_json json;
  json["flight"] = options.flight_dir;
  json["options"] = VoOptionsToJson(options.vo);
  nlohmann::ordered_json totals;
  totals["num_frames"] = summary.num_frames;
  totals["num_loaded"] = summary.num_loaded;
  totals["num_tracked"] = summary.num_tracked;
  totals["num_keyframes"] = summary.num_keyframes;
  totals["num_landmarks"] = map_counts.landmarks;
  totals["num_observations"] = map_counts.observations;
  totals["num_gaps"] = summary.num_gaps;
  totals["seconds"] = summary.seconds;
  nlohmann::ordered_json warnings = nlohmann::ordered_json::array();
  for (const InputWarning& warning : reader.warnings()) {
    warnings.push_back({{"file", warning.file}, {"line", warning.line}, {"message", warning.message}});
  }
  totals["input_warnings"] = warnings;
  // Frames missing from the frame list itself (dropped by the recorder): a time step longer
  // than 1.5 median steps. The VO bridges them with the time-scaled motion model.
  nlohmann::ordered_json dropped = nlohmann::ordered_json::array();
  std::vector<double> steps;
  for (int i = 1; i < summary.num_frames; ++i) {
    steps.push_back(reader.frames()[i].timestamp_s - reader.frames()[i - 1].timestamp_s);
  }
  if (!steps.empty()) {
    std::vector<double> sorted = steps;
    std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
    const double median_step = sorted[sorted.size() / 2];
    for (size_t i = 0; i < steps.size(); ++i) {
      if (median_step > 0.0 && steps[i] > 1.5 * median_step) {
        dropped.push_back({{"after_frame", reader.frames()[i].index},
                           {"before_frame", reader.frames()[i + 1].index},
                           {"missing_frames", std::lround(steps[i] / median_step) - 1},
                           {"gap_s", steps[i]}});
      }
    }
  }
  totals["dropped_frames"] = dropped;
  json["summary"] = totals;
  // The per-frame entries are streamed into the file (at 18 000 frames their JSON tree and
  // text would be ~25 MB at once); the bytes are those of WriteJsonFile with them in place.
  json["report"] = VoReportToJson(report, /*with_frames=*/false);
  WriteFileAtomically(options.output_dir + "/" + kVoReportFileName,
                      [&](std::ostream& out) { WriteJsonWithVoFrames(out, json, report, 2); });
  if (options.verbose) {
    LOG(INFO) << "vo: tracked " << summary.num_tracked << "/" << summary.num_frames << " frames, "
              << summary.num_keyframes << " keyframes, " << map_counts.landmarks
              << " landmarks, " << summary.num_gaps << " gaps, " << summary.seconds << " s";
  }
  return summary;
}

}  // namespace pavemap
