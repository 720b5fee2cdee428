#pragma once

#include <chrono>

namespace pavemap {

// Wall-clock stopwatch, started on construction.
class Timer {
 public:
  Timer() : start_(Clock::now()) {}
  void Restart() { start_ = Clock::now(); }
  double ElapsedSeconds() const;
  double ElapsedMs() const { return 1e3 * ElapsedSeconds(); }

 private:
  using Clock = std::chrono::steady_clock;
  Clock::time_point start_;
};

// Peak resident set size of this process so far, in MiB (from /proc/self/status VmHWM).
double PeakRssMiB();

}  // namespace pavemap
