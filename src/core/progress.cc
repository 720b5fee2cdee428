#include "core/progress.h"

#include <glog/logging.h>

#include <algorithm>
#include <cstdio>

namespace pavemap {

std::string FormatProgressLine(const std::string& label, long done, long total,
                               double elapsed_s) {
  const double rate = elapsed_s > 0.0 ? done / elapsed_s : 0.0;
  char line[512];
  if (done > 0 && rate > 0.0) {
    const double eta = std::max(0L, total - done) / rate;
    std::snprintf(line, sizeof(line), "%s [%ld/%ld] %.1f/s, elapsed %.1f s, ETA %.1f s",
                  label.c_str(), done, total, rate, elapsed_s, eta);
  } else {
    std::snprintf(line, sizeof(line), "%s [%ld/%ld] elapsed %.1f s, ETA ?", label.c_str(), done,
                  total, elapsed_s);
  }
  return line;
}

ProgressReporter::ProgressReporter(std::string label, long total, double interval_s)
    : label_(std::move(label)), total_(total), interval_s_(interval_s) {}

void ProgressReporter::Update(long done) {
  last_done_ = done;
  const double now = timer_.ElapsedSeconds();
  if (now - last_print_s_ >= interval_s_) {
    last_print_s_ = now;
    Print(done);
  }
}

void ProgressReporter::Finish() {
  if (finished_) return;
  finished_ = true;
  // Not again when the last update has just been printed.
  if (last_done_ != last_printed_done_) Print(last_done_);
}

void ProgressReporter::Print(long done) {
  last_printed_done_ = done;
  last_line_ = FormatProgressLine(label_, done, total_, timer_.ElapsedSeconds());
  ++num_lines_printed_;
  LOG(INFO) << last_line_;
}

}  // namespace pavemap
