#pragma once

#include <string>
#include <vector>

#include "pipelines/pipeline_config.h"

namespace pavemap {

struct ReconstructOptions {
  // The flight directory (any supported layout).
  std::string flight_dir;
  // Where every output goes (created when missing).
  std::string output_dir;
  // All stage options.
  PipelineConfig config;

  void Check() const;
};

// Runs the whole reconstruction of one flight into options.output_dir. Throws InputError for
// bad input; earlier outputs in output_dir are only replaced by complete new ones.
void RunReconstruct(const ReconstructOptions& options);

}  // namespace pavemap
