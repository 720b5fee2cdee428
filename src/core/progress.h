#pragma once

#include <string>

#include "core/timer.h"

namespace pavemap {

// Prints "<label> [done/total] rate/s, elapsed, ETA" through glog, at most every `interval_s`
// seconds and once at the end, so long loops show that they are alive without flooding the
// log (COLMAP-style "Fusing image [12/400]").
class ProgressReporter {
 public:
  ProgressReporter(std::string label, long total, double interval_s = 5.0);
  // Call after item `done` (1-based count of finished items).
  void Update(long done);
  // Prints the final line (once, and not when the last update printed it already; later
  // calls do nothing).
  void Finish();

  // The last line printed ("" before the first), and how many were printed: for tests and
  // for callers that want to put the summary into a report.
  const std::string& last_line() const { return last_line_; }
  int num_lines_printed() const { return num_lines_printed_; }

 private:
  void Print(long done);

  std::string label_;
  long total_;
  double interval_s_;
  Timer timer_;
  double last_print_s_ = 0.0;
  long last_done_ = 0;
  long last_printed_done_ = -1;
  bool finished_ = false;
  std::string last_line_;
  int num_lines_printed_ = 0;
};

// "<label> [done/total] 12.5/s, elapsed 8.0 s, ETA 24.0 s". The rate is done / elapsed; the
// ETA assumes the remaining items go at that rate ("ETA ?" before anything is done).
std::string FormatProgressLine(const std::string& label, long done, long total, double elapsed_s);

}  // namespace pavemap
