#include "pipelines/stage_cache.h"

#include <algorithm>
#include <array>
#include <cctype>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <system_error>

#include "core/error.h"
#include "io/atomic_write.h"
#include "io/json_file.h"
#include "pavemap/version.h"

namespace pavemap {
namespace fs = std::filesystem;

namespace {

constexpr std::array<Stage, 5> kStages = {Stage::kVo, Stage::kBa, Stage::kEval, Stage::kMap,
                                          Stage::kPlots};

}  // namespace

const char* ToString(Stage stage) {
  switch (stage) {
    case Stage::kVo:
      return "vo";
    case Stage::kBa:
      return "ba";
    case Stage::kMap:
      return "map";
    case Stage::kEval:
      return "eval";
    case Stage::kPlots:
      return "plots";
  }
  return "?";
}

Stage ParseStage(const std::string& name, const std::string& context) {
  std::string valid;
  for (Stage stage : kStages) {
    if (name == ToString(stage)) return stage;
    valid += std::string(valid.empty() ? "" : ", ") + ToString(stage);
  }
  throw InputError(context + ": unknown stage '" + name + "' (expected one of " + valid + ")");
}

const std::vector<Stage>& AllStages() {
  static const std::vector<Stage> stages(kStages.begin(), kStages.end());
  return stages;
}

Hasher& Hasher::Add(const void* data, size_t size) {
  const unsigned char* bytes = static_cast<const unsigned char*>(data);
  for (size_t i = 0; i < size; ++i) {
    state_ ^= bytes[i];
    state_ *= 1099511628211ull;
  }
  return *this;
}

Hasher& Hasher::Add(const std::string& bytes) {
  // The length first, so that ("ab","c") and ("a","bc") differ.
  Add(static_cast<uint64_t>(bytes.size()));
  return Add(bytes.data(), bytes.size());
}

Hasher& Hasher::Add(uint64_t value) {
  unsigned char bytes[8];
  for (int i = 0; i < 8; ++i) bytes[i] = static_cast<unsigned char>(value >> (8 * i));
  return Add(bytes, sizeof(bytes));
}

std::string Hasher::Hex() const {
  char text[17];
  std::snprintf(text, sizeof(text), "%016llx", static_cast<unsigned long long>(state_));
  return text;
}

namespace {

// Images are fingerprinted by size and modification time whatever their size: an 824x449
// PNG is ~250 KB, below the content limit, and reading every image of a 90 s flight
// (1.4 GB) took 4-5 s of a reconstruct run (results/speed_map.md).
bool IsImageFile(const fs::path& file) {
  std::string extension = file.extension().string();
  std::transform(extension.begin(), extension.end(), extension.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  for (const char* image : {".png", ".jpg", ".jpeg", ".pgm", ".ppm", ".pfm", ".tif", ".tiff",
                            ".bmp", ".exr"}) {
    if (extension == image) return true;
  }
  return false;
}

}  // namespace

std::string FingerprintDirectory(const std::string& flight_dir, uint64_t content_limit_bytes) {
  std::error_code error;
  if (!fs::is_directory(flight_dir, error)) {
    ThrowInputError(flight_dir, "is not a directory");
  }
  std::vector<fs::path> files;
  for (fs::recursive_directory_iterator it(flight_dir, error), end; !error && it != end;
       it.increment(error)) {
    if (it->is_regular_file(error)) files.push_back(it->path());
  }
  if (error) ThrowInputError(flight_dir, "cannot list: " + error.message());
  std::sort(files.begin(), files.end());

  Hasher hasher;
  std::vector<char> buffer;
  for (const fs::path& file : files) {
    const uint64_t size = fs::file_size(file, error);
    if (error) ThrowInputError(file.string(), "cannot stat: " + error.message());
    hasher.Add(fs::relative(file, flight_dir).generic_string()).Add(size);
    if (size <= content_limit_bytes && !IsImageFile(file)) {
      std::ifstream in(file, std::ios::binary);
      if (!in) ThrowInputError(file.string(), "cannot open for reading");
      buffer.resize(size);
      in.read(buffer.data(), static_cast<std::streamsize>(size));
      hasher.Add(buffer.data(), buffer.size());
    } else {
      const auto mtime = fs::last_write_time(file, error);
      if (error) ThrowInputError(file.string(), "cannot stat: " + error.message());
      hasher.Add(static_cast<uint64_t>(mtime.time_since_epoch().count()));
    }
  }
  return hasher.Hex();
}

std::string HashJson(const nlohmann::ordered_json& value) {
  return Hasher().Add(value.dump()).Hex();
}

StageCache::StageCache(std::string output_dir, StageCachePolicy policy)
    : output_dir_(std::move(output_dir)), policy_(policy) {}

std::string StageCache::MakeKey(Stage stage, const std::string& input_fingerprint,
                                const nlohmann::ordered_json& stage_options,
                                const std::vector<std::string>& upstream_keys) {
  Hasher hasher;
  // The code revision is part of every key: a new binary may compute different results.
  hasher.Add(std::string(ToString(stage))).Add(std::string(PAVEMAP_GIT_REVISION));
  hasher.Add(input_fingerprint).Add(stage_options.dump());
  for (const std::string& key : upstream_keys) hasher.Add(key);
  return hasher.Hex();
}

std::string StageCache::RecordPath(Stage stage) const {
  return output_dir_ + "/.pavemap/stages/" + ToString(stage) + ".json";
}

bool StageCache::IsFresh(Stage stage, const std::string& key) const {
  if (policy_.force) return false;
  if (policy_.has_from && static_cast<int>(stage) >= static_cast<int>(policy_.from)) return false;
  const std::string path = RecordPath(stage);
  std::error_code error;
  if (!fs::exists(path, error)) return false;
  nlohmann::json record;
  try {
    record = ReadJsonFile(path);
  } catch (const InputError&) {
    return false;  // an unreadable record only costs a rerun
  }
  if (!record.is_object() || record.value("key", std::string()) != key) return false;
  if (!record.contains("outputs") || !record["outputs"].is_array()) return false;
  for (const nlohmann::json& output : record["outputs"]) {
    if (!output.is_string() || !fs::exists(output_dir_ + "/" + output.get<std::string>(), error)) {
      return false;
    }
  }
  return true;
}

void StageCache::Invalidate(Stage stage) const {
  std::error_code error;
  fs::remove(RecordPath(stage), error);
}

void StageCache::Record(Stage stage, const std::string& key,
                        const std::vector<std::string>& outputs,
                        const nlohmann::ordered_json& summary) const {
  CreateDirectories(output_dir_ + "/.pavemap/stages");
  nlohmann::ordered_json record;
  record["stage"] = ToString(stage);
  record["key"] = key;
  record["outputs"] = outputs;
  record["summary"] = summary;
  WriteJsonFile(RecordPath(stage), record);
}

nlohmann::ordered_json StageCache::Summary(Stage stage) const {
  // Parsed as ordered JSON so the report keeps the stage's own key order.
  const std::string path = RecordPath(stage);
  std::ifstream in(path);
  if (!in) ThrowInputError(path, "cannot open (missing or unreadable)");
  nlohmann::ordered_json record;
  try {
    record = nlohmann::ordered_json::parse(in);
  } catch (const nlohmann::json::parse_error& error) {
    ThrowInputError(path, std::string("malformed JSON: ") + error.what());
  }
  if (!record.is_object() || !record.contains("summary")) return nlohmann::ordered_json::object();
  return record["summary"];
}

}  // namespace pavemap
