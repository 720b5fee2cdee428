#pragma once

#include <string>

#include "core/timer.h"

namespace pavemap {

// Prints "<label> [done/total] rate/s, ETA" through glog, at most every `interval_s` seconds
// and once at the end, so long loops show that they are alive without flooding the log.
class ProgressReporter {
 public:
  ProgressReporter(std::string label, long total, double interval_s = 5.0);
  // Call after item `done` (1-based count of finished items).
  void Update(long done);
  void Finish();

 private:
  void Print(long done);

  std::string label_;
  long total_;
  double interval_s_;
  Timer timer_;
  double last_print_s_ = 0.0;
  long last_done_ = 0;
  bool finished_ = false;
};

}  // namespace pavemap
