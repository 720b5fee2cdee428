#include "pipelines/pipeline_test_util.h"

#include <unistd.h>

#include <filesystem>
#include <nlohmann/json.hpp>

#include "io/calibration.h"
#include "io/json_file.h"
#include "pipelines/stage_cache.h"
#include "support/test_support.h"
#include "synth/synth.h"

namespace pavemap {
namespace testing {
namespace fs = std::filesystem;

std::string SyntheticTestFlight(int seed, double duration_s) {
  const fs::path cache = fs::temp_directory_path() / "pavemap_test_flights";
  fs::create_directories(cache);
  const std::string camera_path = (cache / "camera_412x225.json").string();
  if (!fs::exists(camera_path)) {
    WriteTextFile(camera_path + ".tmp" + std::to_string(::getpid()),
                  R"({"camera_model":"pinhole","image_width":412,"image_height":225,)"
                  R"("fx":212.5,"fy":212.5,"cx":205.75,"cy":112.0,"baseline_m":0.05})");
    fs::rename(camera_path + ".tmp" + std::to_string(::getpid()), camera_path);
  }
  SynthFlightOptions options = PresetFlights(SynthPreset::kDemo).front();
  options.seed = seed;
  options.duration_s = duration_s;
  options.camera_path = camera_path;
  options.disparity_every_n = 0;
  options.write_surface = false;
  const std::string key = HashJson(SynthFlightOptionsToJson(options));
  const fs::path flight = cache / ("seed" + std::to_string(seed) + "_" + key);
  if (fs::exists(flight / "frames.csv")) return flight.string();
  // Rendered beside and renamed into place, so a concurrent or killed test never sees half.
  const fs::path staging = cache / (".staging_" + key + "_" + std::to_string(::getpid()));
  fs::remove_all(staging);
  RenderSynthFlight(options, staging.string());
  std::error_code error;
  fs::rename(staging, flight, error);
  if (error) fs::remove_all(staging);  // another process won the race
  return flight.string();
}

void CopyTree(const std::string& from, const std::string& to) {
  fs::create_directories(fs::path(to).parent_path());
  fs::copy(from, to, fs::copy_options::recursive);
}

}  // namespace testing
}  // namespace pavemap
