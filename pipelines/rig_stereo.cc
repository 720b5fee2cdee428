#include "pipelines/rig_stereo.h"

#include <glog/logging.h>
#include <pthread.h>
#include <sched.h>
#include <sys/resource.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <algorithm>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <exception>
#include <map>
#include <mutex>
#include <opencv2/core/utility.hpp>
#include <thread>
#include <utility>

#include "core/timer.h"
#include "io/flight_reader.h"
#include "mapping/disparity_refinement.h"
#include "stereo/stereo_matcher.h"
#include "vo/spill_file.h"

namespace pavemap {

RigStereo ComputeRigStereo(const StereoMatcher& matcher, const cv::Mat& left_gray,
                           const cv::Mat& right_gray, const PipelineConfig& config) {
  const Timer timer;
  StereoOutputs outputs;
  outputs.depth = true;
  outputs.normals = true;
  outputs.normals_downsample = config.mapping.fusion.normal_downsample;
  outputs.plane = false;
  FrameStereo stereo = matcher.Compute(left_gray, right_gray, outputs);
  RigStereo result;
  if (!stereo.ok) {
    result.failure = stereo.failure;
  } else {
    const cv::Mat disparity =
        RefineDisparity(left_gray, right_gray, stereo.disparity, config.mapping.refinement);
    result.depth_m = DepthFromDisparity(disparity, matcher.rig());
    result.confidence = stereo.confidence;
    result.normal_in_cam = stereo.normals;
    result.ok = true;
  }
  result.ms = timer.ElapsedMs();
  return result;
}

namespace {

// Without a file on disk the results take memory: then only this much is prefetched.
constexpr uint64_t kMemoryOnlyBudgetBytes = 64ull << 20;

// A record: header, failure text, then each matrix as rows, cols, type and its bytes.
struct RecordHeader {
  int32_t ok = 0;
  int32_t failure_bytes = 0;
  double ms = 0.0;
};
struct MatHeader {
  int32_t rows = 0, cols = 0, type = 0;
};

void AppendMat(const cv::Mat& mat, SpillFile* spill) {
  const cv::Mat continuous = mat.isContinuous() ? mat : mat.clone();
  MatHeader header;
  header.rows = continuous.rows;
  header.cols = continuous.cols;
  header.type = continuous.type();
  spill->Append(&header, sizeof(header));
  const size_t size = continuous.total() * continuous.elemSize();
  if (size > 0) spill->Append(continuous.data, size);
}

// Appends the record of one keyframe; returns its offset.
uint64_t AppendRecord(const RigStereo& result, SpillFile* spill) {
  RecordHeader header;
  header.ok = result.ok ? 1 : 0;
  header.failure_bytes = static_cast<int32_t>(result.failure.size());
  header.ms = result.ms;
  const uint64_t offset = spill->Append(&header, sizeof(header));
  spill->Append(result.failure.data(), result.failure.size());
  AppendMat(result.depth_m, spill);
  AppendMat(result.confidence, spill);
  AppendMat(result.normal_in_cam, spill);
  return offset;
}

// Reads a record back piece by piece, each matrix straight into its own buffer (no copy of
// the whole record: the map stage's workers read several at a time).
class RecordReader {
 public:
  RecordReader(const SpillFile& spill, uint64_t offset) : spill_(spill), offset_(offset) {}
  void Read(void* data, size_t size) {
    spill_.Read(offset_, data, size);
    offset_ += size;
  }
  cv::Mat ReadMat() {
    MatHeader header;
    Read(&header, sizeof(header));
    if (header.rows <= 0 || header.cols <= 0) return cv::Mat();
    cv::Mat mat(header.rows, header.cols, header.type);
    Read(mat.data, mat.total() * mat.elemSize());
    return mat;
  }

 private:
  const SpillFile& spill_;
  uint64_t offset_;
};

RigStereo ReadRecord(const SpillFile& spill, uint64_t offset) {
  RecordReader reader(spill, offset);
  RecordHeader header;
  reader.Read(&header, sizeof(header));
  RigStereo result;
  result.ok = header.ok != 0;
  result.ms = header.ms;
  result.failure.resize(static_cast<size_t>(header.failure_bytes));
  reader.Read(result.failure.data(), result.failure.size());
  result.depth_m = reader.ReadMat();
  result.confidence = reader.ReadMat();
  result.normal_in_cam = reader.ReadMat();
  return result;
}

}  // namespace

struct RigStereoPrefetch::State {
  std::string flight_dir;
  PipelineConfig config;
  uint64_t max_bytes = 0;
  std::thread thread;

  mutable std::mutex mutex;  // guards everything below
  std::condition_variable queued;            // a keyframe was added, or stop
  mutable std::condition_variable progress;  // a keyframe was done, or the prefetch ended
  std::deque<int> queue;
  bool busy = false;   // a keyframe is being computed
  bool stop = false;
  bool ended = false;  // the thread has returned (stop, the budget or an error)
  SpillFile spill;
  std::map<int, uint64_t> records;  // frame index -> offset of its record in `spill`
  double ms = 0.0;

  void Run() {
    pthread_setname_np(pthread_self(), "rig-prefetch");  // for profilers and top -H
    // Idle priority: the stages beside it are on the critical path, this is not. SCHED_IDLE
    // runs only when a core would otherwise be idle; nice 19 where it is not allowed.
    const sched_param param{};
    if (pthread_setschedparam(pthread_self(), SCHED_IDLE, &param) != 0) {
      setpriority(PRIO_PROCESS, static_cast<id_t>(::syscall(SYS_gettid)), 19);
    }
    // OpenCV runs one parallel_for_ at a time in the process and runs the loops nested in it
    // inline. A one-element parallel_for_ is run inline with that mark set, so the stereo
    // below stays on this thread instead of waking OpenCV's pool (which does not run at this
    // thread's priority) beside the other stages.
    cv::parallel_for_(cv::Range(0, 1), [this](const cv::Range&) {
      try {
        Prefetch();
      } catch (const std::exception& error) {
        LOG(INFO) << "rig stereo prefetch ended early: " << error.what();
      } catch (...) {
        LOG(INFO) << "rig stereo prefetch ended early";
      }
    });
    const std::lock_guard<std::mutex> lock(mutex);
    ended = true;
    busy = false;
    progress.notify_all();
  }

  // The next queued keyframe; false on stop.
  bool Next(int* frame_index) {
    std::unique_lock<std::mutex> lock(mutex);
    queued.wait(lock, [this] { return stop || !queue.empty(); });
    if (stop) return false;
    *frame_index = queue.front();
    queue.pop_front();
    busy = true;
    return true;
  }

  void Prefetch() {
    FlightReaderOptions input = config.input;
    input.keep_color = false;  // the gray pair is the same; colour is the map stage's
    FlightReader reader(flight_dir, input);
    const StereoMatcher matcher(reader.rig(), config.stereo);
    int frame_index = 0;
    while (Next(&frame_index)) {
      StereoFrame frame;
      if (!reader.LoadFrame(frame_index, &frame)) return;  // the map stage reports it
      const RigStereo result =
          ComputeRigStereo(matcher, frame.left_gray, frame.right_gray, config);
      const std::lock_guard<std::mutex> lock(mutex);
      records[frame_index] = AppendRecord(result, &spill);
      ms += result.ms;
      busy = false;
      progress.notify_all();
      const uint64_t budget =
          RigStereoPrefetchBudget(spill.memory_only() || spill.in_ram(), max_bytes);
      if (spill.size() >= budget) return;
    }
  }
};

uint64_t RigStereoPrefetchBudget(bool results_take_memory, uint64_t max_bytes) {
  return results_take_memory ? std::min(max_bytes, kMemoryOnlyBudgetBytes) : max_bytes;
}

RigStereoPrefetch::RigStereoPrefetch(std::string flight_dir, PipelineConfig config,
                                     uint64_t max_bytes)
    : state_(std::make_unique<State>()) {
  state_->flight_dir = std::move(flight_dir);
  state_->config = std::move(config);
  state_->max_bytes = max_bytes;
  State* state = state_.get();
  state_->thread = std::thread([state] { state->Run(); });
}

RigStereoPrefetch::~RigStereoPrefetch() { Stop(); }

void RigStereoPrefetch::Add(int frame_index) {
  const std::lock_guard<std::mutex> lock(state_->mutex);
  if (state_->ended || state_->stop) return;
  state_->queue.push_back(frame_index);
  state_->queued.notify_one();
}

void RigStereoPrefetch::Stop() {
  {
    const std::lock_guard<std::mutex> lock(state_->mutex);
    state_->stop = true;
    state_->queued.notify_one();
  }
  if (state_->thread.joinable()) state_->thread.join();
}

void RigStereoPrefetch::Wait() const {
  std::unique_lock<std::mutex> lock(state_->mutex);
  state_->progress.wait(lock, [this] {
    return state_->ended || (state_->queue.empty() && !state_->busy);
  });
}

bool RigStereoPrefetch::Get(int frame_index, RigStereo* out) const {
  const std::lock_guard<std::mutex> lock(state_->mutex);
  const auto it = state_->records.find(frame_index);
  if (it == state_->records.end()) return false;
  *out = ReadRecord(state_->spill, it->second);
  return true;
}

int RigStereoPrefetch::num_prefetched() const {
  const std::lock_guard<std::mutex> lock(state_->mutex);
  return static_cast<int>(state_->records.size());
}

double RigStereoPrefetch::prefetch_ms() const {
  const std::lock_guard<std::mutex> lock(state_->mutex);
  return state_->ms;
}

}  // namespace pavemap
