#include "core/timer.h"

#include <fstream>
#include <string>

namespace pavemap {

double Timer::ElapsedSeconds() const {
  return std::chrono::duration<double>(Clock::now() - start_).count();
}

double PeakRssMiB() {
  std::ifstream status("/proc/self/status");
  std::string key;
  while (status >> key) {
    if (key == "VmHWM:") {
      double kib = 0.0;
      status >> kib;
      return kib / 1024.0;
    }
    std::string rest;
    std::getline(status, rest);
  }
  return 0.0;
}

}  // namespace pavemap
