#include "pipelines/reconstruct.h"

#include <glog/logging.h>

#include <nlohmann/json.hpp>

#include "core/error.h"
#include "io/atomic_write.h"
#include "io/flight_reader.h"
#include "io/json_file.h"

namespace pavemap {

void ReconstructOptions::Check() const {
  if (flight_dir.empty()) throw InputError("reconstruct: the flight directory is required");
  if (output_dir.empty()) throw InputError("reconstruct: the output directory (-o) is required");
  config.Check();
}

void RunReconstruct(const ReconstructOptions& options) {
  options.Check();
  FlightReader reader(options.flight_dir, options.config.input);
  LOG(INFO) << "flight " << options.flight_dir << ": " << reader.num_frames() << " frames, layout "
            << ToString(reader.layout());
  CreateDirectories(options.output_dir);
  WriteJsonFile(options.output_dir + "/config_used.json", PipelineConfigToJson(options.config));
}

}  // namespace pavemap
