#pragma once

#include <string>
#include <vector>

#include "pipelines/pipeline_config.h"
#include "pipelines/stage_cache.h"

namespace pavemap {

struct ReconstructOptions {
  // The flight directory (any supported layout).
  std::string flight_dir;
  // Where every output goes (created when missing).
  std::string output_dir;
  // All stage options.
  PipelineConfig config;
  // Label of the method in the evaluation tables ("ours"; the batch's λ = 0 ablation runs
  // are "lambda0").
  std::string method = "ours";
  // Row label of the evaluation tables; empty: the flight directory's name.
  std::string flight_name;
  // Threads inside the flight (OpenCV and the stages); 0: all cores. Results do not depend on it.
  int num_threads = 0;
  // Which cached stages to redo (--force, --from STAGE).
  StageCachePolicy cache;

  void Check() const;
};

// Runs the whole reconstruction of one flight into options.output_dir. Throws InputError for
// bad input; earlier outputs in output_dir are only replaced by complete new ones. The run is
// complete when OUT/report.json exists: it is removed first and written last.
void RunReconstruct(const ReconstructOptions& options);

// Hash of the configuration as written to config_used.json.
std::string ConfigHash(const PipelineConfig& config);

// True when `output_dir`/report.json records a complete run of this configuration and method
// on a flight with this input fingerprint (FingerprintDirectory); otherwise false with the
// reason in *reason.
bool IsReconstructionFinished(const std::string& output_dir, const std::string& config_hash,
                              const std::string& method, const std::string& input_fingerprint,
                              std::string* reason);

}  // namespace pavemap
