#pragma once

// Stage caching of `pavemap reconstruct` inside its output directory.
//
// Every stage has a key: a hash of the flight's input fingerprint, the stage's own options, the
// keys of the stages it reads from and the code revision. When a stage finishes, its outputs
// are committed (atomically) first and its record OUT/.pavemap/stages/<stage>.json last, so a
// record always describes complete outputs. On a rerun a stage is skipped when its record holds
// the same key and every output it lists still exists; otherwise it runs again. A stage that is
// about to run drops its record first, so a run killed inside the stage never leaves a record
// that points at outputs of a different key.

#include <cstdint>
#include <nlohmann/json_fwd.hpp>
#include <string>
#include <vector>

namespace pavemap {

// The stages of a reconstruction, in execution order.
enum class Stage {
  kVo,     // one streaming pass: per-frame ground normal (fast stereo path) + stereo VO
  kBa,     // full bundle adjustment: keyframes.tum, trajectory.tum
  kEval,   // ATE/RDE against GPS or ground truth: eval/, trajectory_enu.tum, enu_from_world
  kMap,    // dense stereo at keyframes fused into map.ply (georeferenced when GPS exists)
  kPlots,  // eval/plots/
};
const char* ToString(Stage stage);
// Throws InputError naming `context` and the valid names for an unknown name.
Stage ParseStage(const std::string& name, const std::string& context);
const std::vector<Stage>& AllStages();

// FNV-1a, 64 bit. Not cryptographic: it only has to tell changed inputs from unchanged ones.
class Hasher {
 public:
  Hasher& Add(const std::string& bytes);
  Hasher& Add(const void* data, size_t size);
  Hasher& Add(uint64_t value);
  uint64_t value() const { return state_; }
  // 16 lowercase hex digits.
  std::string Hex() const;

 private:
  uint64_t state_ = 14695981039346656037ull;
};

// Fingerprint of everything below `flight_dir` (recursively, in sorted order): each file's
// relative path and size, plus the content of files up to `content_limit_bytes` (calibration,
// frame lists, GPS, ground truth) and the modification time of images (by extension: .png,
// .jpg, .pgm, ...) and of larger files, so that a flight of thousands of images is
// fingerprinted in milliseconds, yet any edit is seen.
std::string FingerprintDirectory(const std::string& flight_dir,
                                 uint64_t content_limit_bytes = 1 << 20);

// Hash of a JSON value's canonical dump (key order as given).
std::string HashJson(const nlohmann::ordered_json& value);

// What to redo.
struct StageCachePolicy {
  // Redo every stage.
  bool force = false;
  // Redo this stage and everything after it (the ones before are reused when fresh).
  bool has_from = false;
  Stage from = Stage::kVo;
};

class StageCache {
 public:
  StageCache(std::string output_dir, StageCachePolicy policy);

  // The key of `stage` from its parts; `upstream_keys` are the keys of the stages it reads.
  static std::string MakeKey(Stage stage, const std::string& input_fingerprint,
                             const nlohmann::ordered_json& stage_options,
                             const std::vector<std::string>& upstream_keys);

  // True when the stage may be skipped: the policy allows it, its record has `key`, and every
  // output it lists exists.
  bool IsFresh(Stage stage, const std::string& key) const;
  // Removes the stage's record (before the stage runs).
  void Invalidate(Stage stage) const;
  // Writes the record after the outputs are committed. `outputs` are paths relative to the
  // output directory; `summary` is what report.json shows for the stage (also when skipped).
  void Record(Stage stage, const std::string& key, const std::vector<std::string>& outputs,
              const nlohmann::ordered_json& summary) const;
  // The summary stored with a fresh record.
  nlohmann::ordered_json Summary(Stage stage) const;

  std::string RecordPath(Stage stage) const;

 private:
  std::string output_dir_;
  StageCachePolicy policy_;
};

}  // namespace pavemap
