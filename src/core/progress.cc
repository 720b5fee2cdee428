#include "core/progress.h"

#include <glog/logging.h>

#include <cstdio>

namespace pavemap {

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
  if (!finished_) {
    finished_ = true;
    Print(last_done_);
  }
}

void ProgressReporter::Print(long done) {
  const double elapsed = timer_.ElapsedSeconds();
  const double rate = elapsed > 0.0 ? done / elapsed : 0.0;
  const double eta = rate > 0.0 ? (total_ - done) / rate : 0.0;
  char line[256];
  std::snprintf(line, sizeof(line), "%s [%ld/%ld] %.1f/s, elapsed %.1f s, ETA %.1f s",
                label_.c_str(), done, total_, rate, elapsed, eta);
  LOG(INFO) << line;
}

}  // namespace pavemap
