#include "pipelines/batch.h"

#include <fcntl.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <glog/logging.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>
#include <thread>

#include "core/error.h"
#include "core/timer.h"
#include "eval/evaluate.h"
#include "io/atomic_write.h"
#include "io/flight_reader.h"
#include "io/json_file.h"
#include "pipelines/reconstruct.h"
#include "pipelines/stage_cache.h"

namespace pavemap {
namespace fs = std::filesystem;

namespace {

constexpr const char* kOursMethod = "ours";
constexpr const char* kBaselineMethod = "lambda0";

// One child reconstruct: a flight with one method.
struct BatchUnit {
  std::string name;    // "<flight>" or "<flight>/lambda0"
  std::string flight;  // the flight's name
  std::string method;
  std::string flight_dir;
  std::string output_dir;
  std::string config_path;
  std::string config_hash;
  std::string fingerprint;
  int num_frames = 0;
  bool finished_before = false;
};

std::string Absolute(const std::string& path) {
  return fs::absolute(fs::path(path)).lexically_normal().string();
}

std::string NowUtc() {
  const std::time_t now = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&now, &tm);
  char text[32];
  std::strftime(text, sizeof(text), "%Y-%m-%dT%H:%M:%SZ", &tm);
  return text;
}

// Shell single-quoting for the generated job scripts.
std::string ShellQuote(const std::string& text) {
  std::string quoted = "'";
  for (char c : text) {
    if (c == '\'') {
      quoted += "'\\''";
    } else {
      quoted += c;
    }
  }
  return quoted + "'";
}

std::string FormatDuration(double seconds) {
  if (!std::isfinite(seconds) || seconds < 0) return "?";
  const long s = std::lround(seconds);
  char text[32];
  if (s >= 3600) {
    std::snprintf(text, sizeof(text), "%ldh%02ldm", s / 3600, (s % 3600) / 60);
  } else if (s >= 60) {
    std::snprintf(text, sizeof(text), "%ldm%02lds", s / 60, s % 60);
  } else {
    std::snprintf(text, sizeof(text), "%lds", s);
  }
  return text;
}

// The λ = 0 baseline: every normal weight of the configuration set to zero.
void ZeroNormalWeights(nlohmann::ordered_json* json, int* count) {
  for (auto it = json->begin(); it != json->end(); ++it) {
    if (it->is_object()) {
      ZeroNormalWeights(&*it, count);
    } else if (it.key() == "normal_weight" && it->is_number()) {
      *it = 0.0;
      ++*count;
    }
  }
}

PipelineConfig BaselineConfig(const PipelineConfig& config) {
  nlohmann::ordered_json json = PipelineConfigToJson(config);
  int count = 0;
  ZeroNormalWeights(&json, &count);
  if (count == 0) {
    LOG(WARNING) << "batch --ablation: the configuration has no 'normal_weight' option, so the "
                    "lambda0 baseline equals the main method";
  }
  return PipelineConfigFromJson(nlohmann::json::parse(json.dump()), "batch --ablation");
}

// Last line of a log that reads like an error, else its last non-empty line.
std::string ErrorFromLog(const std::string& log_path) {
  std::ifstream in(log_path);
  std::string line, last, error;
  while (std::getline(in, line)) {
    if (line.empty()) continue;
    last = line;
    if (line.find("error") != std::string::npos || line.find("Error") != std::string::npos ||
        line.find("Check failed") != std::string::npos) {
      error = line;
    }
  }
  return error.empty() ? last : error;
}

std::string ExitDescription(int status) {
  if (WIFEXITED(status)) return "exit code " + std::to_string(WEXITSTATUS(status));
  if (WIFSIGNALED(status)) return std::string("killed by signal ") + strsignal(WTERMSIG(status));
  return "abnormal end";
}

int ExitCodeOf(int status) {
  if (WIFEXITED(status)) return WEXITSTATUS(status);
  if (WIFSIGNALED(status)) return 128 + WTERMSIG(status);
  return 255;
}

// Starts `argv` with stdout+stderr appended to `log_path`. The child dies with this process
// (PR_SET_PDEATHSIG), so a killed batch leaves no orphan writing into OUT.
pid_t SpawnChild(const std::vector<std::string>& argv, const std::string& log_path) {
  std::vector<char*> args;
  for (const std::string& arg : argv) args.push_back(const_cast<char*>(arg.c_str()));
  args.push_back(nullptr);
  const int log_fd = ::open(log_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (log_fd < 0) throw std::runtime_error(log_path + ": cannot open the log for writing");
  const pid_t parent = ::getpid();
  const pid_t pid = ::fork();
  if (pid < 0) {
    ::close(log_fd);
    throw std::runtime_error("batch: fork failed");
  }
  if (pid == 0) {
    ::prctl(PR_SET_PDEATHSIG, SIGKILL);
    if (::getppid() != parent) ::_exit(127);  // the parent died before prctl took effect
    ::dup2(log_fd, STDOUT_FILENO);
    ::dup2(log_fd, STDERR_FILENO);
    const int null_fd = ::open("/dev/null", O_RDONLY);
    if (null_fd >= 0) ::dup2(null_fd, STDIN_FILENO);
    ::execv(args[0], args.data());
    ::_exit(127);
  }
  ::close(log_fd);
  return pid;
}

std::vector<std::string> ReconstructArgv(const std::string& binary, const BatchUnit& unit,
                                         int threads, bool force) {
  std::vector<std::string> argv = {binary,           "reconstruct", unit.flight_dir,
                                   "-o",             unit.output_dir,
                                   "--config",       unit.config_path,
                                   "--method",       unit.method,
                                   "--name",         unit.flight,
                                   "--threads",      std::to_string(threads)};
  if (force) argv.push_back("--force");
  return argv;
}

nlohmann::ordered_json UnitToJson(const BatchUnit& unit) {
  nlohmann::ordered_json j;
  j["name"] = unit.name;
  j["flight"] = unit.flight;
  j["method"] = unit.method;
  j["flight_dir"] = unit.flight_dir;
  j["output_dir"] = unit.output_dir;
  j["config"] = unit.config_path;
  j["config_hash"] = unit.config_hash;
  j["input_fingerprint"] = unit.fingerprint;
  j["num_frames"] = unit.num_frames;
  j["finished_before"] = unit.finished_before;
  return j;
}

BatchUnit UnitFromJson(const nlohmann::json& j, const std::string& context) {
  BatchUnit unit;
  try {
    unit.name = j.at("name").get<std::string>();
    unit.flight = j.at("flight").get<std::string>();
    unit.method = j.at("method").get<std::string>();
    unit.flight_dir = j.at("flight_dir").get<std::string>();
    unit.output_dir = j.at("output_dir").get<std::string>();
    unit.config_path = j.at("config").get<std::string>();
    unit.config_hash = j.at("config_hash").get<std::string>();
    unit.fingerprint = j.at("input_fingerprint").get<std::string>();
    unit.num_frames = j.at("num_frames").get<int>();
    unit.finished_before = j.at("finished_before").get<bool>();
  } catch (const nlohmann::json::exception& error) {
    throw InputError(context + ": malformed unit entry: " + error.what());
  }
  return unit;
}

std::string PlanPath(const std::string& output_dir) {
  return output_dir + "/.pavemap/plan.json";
}
std::string RunStatusPath(const BatchUnit& unit) {
  return unit.output_dir + "/.pavemap/run_status.json";
}

struct Plan {
  std::string run_id;
  std::string root_dir;
  std::string executor;
  std::vector<BatchUnit> units;
};

void WritePlan(const std::string& output_dir, const Plan& plan) {
  nlohmann::ordered_json j;
  j["run_id"] = plan.run_id;
  j["root_dir"] = plan.root_dir;
  j["executor"] = plan.executor;
  j["created"] = NowUtc();
  j["units"] = nlohmann::ordered_json::array();
  for (const BatchUnit& unit : plan.units) j["units"].push_back(UnitToJson(unit));
  WriteJsonFile(PlanPath(output_dir), j);
}

Plan ReadPlan(const std::string& output_dir) {
  const std::string path = PlanPath(output_dir);
  const nlohmann::json j = ReadJsonFile(path);
  Plan plan;
  try {
    plan.run_id = j.at("run_id").get<std::string>();
    plan.root_dir = j.at("root_dir").get<std::string>();
    plan.executor = j.at("executor").get<std::string>();
    for (const nlohmann::json& unit : j.at("units")) plan.units.push_back(UnitFromJson(unit, path));
  } catch (const nlohmann::json::exception& error) {
    ThrowInputError(path, std::string("malformed batch plan: ") + error.what());
  }
  return plan;
}

// What one run of a unit ended with, for the merge.
struct RunStatus {
  std::string run_id;
  int exit_code = 0;
  std::string description;
  double wall_s = 0.0;
  std::string log;
  std::string job_id;
  std::string task_id;
};

void WriteRunStatus(const BatchUnit& unit, const RunStatus& status) {
  CreateDirectories(unit.output_dir + "/.pavemap");
  nlohmann::ordered_json j;
  j["run_id"] = status.run_id;
  j["exit_code"] = status.exit_code;
  j["description"] = status.description;
  j["wall_s"] = status.wall_s;
  j["log"] = status.log;
  if (!status.job_id.empty()) {
    j["slurm_job_id"] = status.job_id;
    j["slurm_task_id"] = status.task_id;
  }
  j["finished"] = NowUtc();
  WriteJsonFile(RunStatusPath(unit), j);
}

bool ReadRunStatus(const BatchUnit& unit, const std::string& run_id, RunStatus* status) {
  std::error_code error;
  if (!fs::exists(RunStatusPath(unit), error)) return false;
  try {
    const nlohmann::json j = ReadJsonFile(RunStatusPath(unit));
    if (j.value("run_id", std::string()) != run_id) return false;  // from an earlier run
    status->run_id = run_id;
    status->exit_code = j.value("exit_code", 0);
    status->description = j.value("description", std::string());
    status->wall_s = j.value("wall_s", 0.0);
    status->log = j.value("log", std::string());
    status->job_id = j.value("slurm_job_id", std::string());
    status->task_id = j.value("slurm_task_id", std::string());
  } catch (const InputError&) {
    return false;
  }
  return true;
}

// Discovers the flights, writes the per-method configurations, decides which units are
// finished already.
Plan MakePlan(const BatchOptions& options, const std::string& output_dir) {
  Plan plan;
  plan.root_dir = Absolute(options.root_dir);
  plan.executor = ToString(options.executor);
  plan.run_id = NowUtc() + "-" + std::to_string(::getpid());

  CreateDirectories(output_dir + "/.pavemap");
  struct Method {
    std::string name;
    PipelineConfig config;
  };
  std::vector<Method> methods = {{kOursMethod, options.config}};
  if (options.ablation) methods.push_back({kBaselineMethod, BaselineConfig(options.config)});
  for (const Method& method : methods) {
    WriteJsonFile(output_dir + "/.pavemap/config_" + method.name + ".json",
                  PipelineConfigToJson(method.config));
  }

  const std::vector<BatchFlight> flights = DiscoverFlights(plan.root_dir, output_dir);
  if (flights.empty()) {
    ThrowInputError(plan.root_dir, "no flight directory found (looked for the pavemap, KITTI "
                                   "and EuRoC layouts)");
  }
  for (const BatchFlight& flight : flights) {
    int num_frames = 0;
    std::string fingerprint;
    try {
      FlightReaderOptions reader_options = options.config.input;
      FlightReader reader(flight.flight_dir, reader_options);
      num_frames = reader.num_frames();
    } catch (const std::exception& error) {
      // The unit will fail in its own process and report this; the batch goes on.
      LOG(WARNING) << "batch: " << flight.flight_dir << ": " << error.what();
    }
    try {
      fingerprint = FingerprintDirectory(flight.flight_dir);
    } catch (const std::exception& error) {
      LOG(WARNING) << "batch: " << flight.flight_dir << ": " << error.what();
    }
    for (const Method& method : methods) {
      BatchUnit unit;
      unit.flight = flight.name;
      unit.method = method.name;
      unit.name = method.name == kOursMethod ? flight.name : flight.name + "/" + method.name;
      unit.flight_dir = flight.flight_dir;
      unit.output_dir = output_dir + "/" + unit.name;
      unit.config_path = output_dir + "/.pavemap/config_" + method.name + ".json";
      unit.config_hash = ConfigHash(method.config);
      unit.fingerprint = fingerprint;
      unit.num_frames = num_frames;
      std::string reason;
      unit.finished_before =
          !options.force && !fingerprint.empty() &&
          IsReconstructionFinished(unit.output_dir, unit.config_hash, unit.method, fingerprint,
                                   &reason);
      plan.units.push_back(unit);
    }
  }
  WritePlan(output_dir, plan);
  return plan;
}

int ThreadsPerFlight(const BatchOptions& options) {
  if (options.threads_per_flight > 0) return options.threads_per_flight;
  const int cores = std::max(1u, std::thread::hardware_concurrency());
  return std::max(1, cores / std::max(1, options.jobs));
}

// The local executor: up to `jobs` child reconstructs at a time.
void RunLocal(const BatchOptions& options, const Plan& plan) {
  const int threads = ThreadsPerFlight(options);
  std::vector<size_t> pending;
  long total_frames = 0;
  for (size_t i = 0; i < plan.units.size(); ++i) {
    if (!plan.units[i].finished_before) {
      pending.push_back(i);
      total_frames += plan.units[i].num_frames;
    }
  }
  const size_t num_reused = plan.units.size() - pending.size();
  LOG(INFO) << "batch: " << plan.units.size() << " units (" << num_reused
            << " finished before, skipped), " << pending.size() << " to run, " << options.jobs
            << " at a time with " << threads << " thread(s) each";

  struct Running {
    size_t unit;
    Timer timer;
    std::string log;
  };
  std::map<pid_t, Running> running;
  size_t next = 0, done = 0, failed = 0;
  long frames_done = 0;
  const Timer batch_timer;
  while (next < pending.size() || !running.empty()) {
    while (next < pending.size() && static_cast<int>(running.size()) < options.jobs) {
      const BatchUnit& unit = plan.units[pending[next]];
      CreateDirectories(unit.output_dir);
      const std::string log = unit.output_dir + "/reconstruct.log";
      const pid_t pid =
          SpawnChild(ReconstructArgv(options.pavemap_binary, unit, threads, options.force), log);
      LOG(INFO) << "batch: started " << unit.name << " (" << unit.num_frames << " frames)";
      running.emplace(pid, Running{pending[next], Timer(), log});
      ++next;
    }
    int status = 0;
    const pid_t pid = ::waitpid(-1, &status, 0);
    if (pid < 0) {
      if (errno == EINTR) continue;
      throw std::runtime_error("batch: waitpid failed");
    }
    auto it = running.find(pid);
    if (it == running.end()) continue;
    const BatchUnit& unit = plan.units[it->second.unit];
    RunStatus run;
    run.run_id = plan.run_id;
    run.exit_code = ExitCodeOf(status);
    run.description = ExitDescription(status);
    run.wall_s = it->second.timer.ElapsedSeconds();
    run.log = it->second.log;
    WriteRunStatus(unit, run);
    running.erase(it);
    ++done;
    frames_done += unit.num_frames;
    if (run.exit_code != 0) {
      ++failed;
      LOG(WARNING) << "batch: " << unit.name << " FAILED (" << run.description
                   << "): " << ErrorFromLog(run.log) << " [log: " << run.log << "]";
    }
    const double elapsed = batch_timer.ElapsedSeconds();
    const double fps = elapsed > 0 ? frames_done / elapsed : 0.0;
    const double eta = fps > 0 ? (total_frames - frames_done) / fps : NAN;
    char line[256];
    std::snprintf(line, sizeof(line),
                  "batch [%zu/%zu flights done, %zu failed] %s in %.1f s; %.1f frames/s, ETA %s",
                  done + num_reused, plan.units.size(), failed, unit.name.c_str(), run.wall_s, fps,
                  FormatDuration(eta).c_str());
    LOG(INFO) << line;
  }
}

// What a user of many flights looks at first in a finished unit's report.json: whether its
// input had problems and whether the VO lost track (the details stay in that report).
nlohmann::ordered_json UnitHealth(const std::string& report_path) {
  const nlohmann::json report = ReadJsonFile(report_path);
  nlohmann::ordered_json health;
  health["input_warnings"] = report.contains("warnings") ? report["warnings"].size() : 0;
  health["tracking_gaps"] = report.contains("tracking_gaps") ? report["tracking_gaps"].size() : 0;
  const nlohmann::json::json_pointer tracked("/stages/vo/summary/num_tracked");
  if (report.contains(tracked)) health["frames_tracked"] = report[tracked];
  return health;
}

// OUT/summary/ is eval's merge over the finished units' eval/ directories (one row per
// flight, one column group per method, Total = mean of the flights); the paper's two tables
// are published at the top: summary.md (every metric, then `attention`: the units to look
// at), summary.csv and summary.tex (ATE horizontal, Table I), summary_rde.csv and
// summary_rde.tex (Table II).
std::vector<std::string> WriteBatchSummary(const std::string& output_dir,
                                           const std::vector<std::string>& eval_dirs,
                                           const std::string& attention) {
  std::vector<std::string> written;
  std::error_code error;
  if (eval_dirs.empty()) {
    for (const char* name : {"summary.csv", "summary.tex", "summary_rde.csv", "summary_rde.tex"}) {
      fs::remove(output_dir + "/" + name, error);  // no finished flight: no table
    }
    WriteFileAtomically(output_dir + "/summary.md", attention);
    written.push_back(output_dir + "/summary.md");
    return written;
  }
  MergeOptions merge;
  merge.input_dirs = eval_dirs;
  merge.output_dir = output_dir + "/summary";
  RunMergeEvaluations(merge);
  const std::vector<std::pair<std::string, std::string>> published = {
      {"tables.md", "summary.md"},
      {"table_ate_horizontal.csv", "summary.csv"},
      {"table_ate_horizontal.tex", "summary.tex"},
      {"table_rde.csv", "summary_rde.csv"},
      {"table_rde.tex", "summary_rde.tex"}};
  for (const auto& [from, to] : published) {
    const std::string source = merge.output_dir + "/" + from;
    if (!fs::exists(source, error)) continue;
    std::ifstream in(source, std::ios::binary);
    std::stringstream buffer;
    buffer << in.rdbuf();
    if (to == "summary.md") buffer << '\n' << attention;
    WriteFileAtomically(output_dir + "/" + to, buffer.str());
    written.push_back(output_dir + "/" + to);
  }
  return written;
}

// summary.md's last section: the units that failed or whose report has input warnings or
// tracking gaps, one line each, so that those of a hundred flights are found at a glance.
std::string AttentionSection(const nlohmann::ordered_json& units) {
  std::ostringstream out;
  out << "## Flights to look at\n\n";
  int listed = 0;
  for (const nlohmann::ordered_json& unit : units) {
    const std::string name = "`" + unit["name"].get<std::string>() + "`";  // flight[/method]
    if (unit["status"] == "failed") {
      out << "- " << name << ": **failed**: " << unit.value("error", std::string()) << '\n';
      ++listed;
      continue;
    }
    const size_t warnings = unit.value("input_warnings", size_t{0});
    const size_t gaps = unit.value("tracking_gaps", size_t{0});
    if (warnings == 0 && gaps == 0) continue;
    out << "- " << name << ": " << warnings << " input warning(s), " << gaps
        << " tracking gap(s) (" << unit["output_dir"].get<std::string>() << "/report.json)\n";
    ++listed;
  }
  if (listed == 0) {
    out << "None: all " << units.size()
        << " units finished without input warnings or tracking gaps.\n";
  }
  return out.str();
}

// ---- Slurm ----------------------------------------------------------------------------------

std::string SlurmCommand(const SlurmOptions& slurm, const std::string& name) {
  return slurm.bin_dir.empty() ? name : slurm.bin_dir + "/" + name;
}

// Runs a shell command, returns its exit status and its stdout+stderr.
int RunShell(const std::string& command, std::string* output) {
  output->clear();
  FILE* pipe = ::popen((command + " 2>&1").c_str(), "r");
  if (pipe == nullptr) throw std::runtime_error("cannot run: " + command);
  char buffer[4096];
  size_t n;
  while ((n = std::fread(buffer, 1, sizeof(buffer), pipe)) > 0) output->append(buffer, n);
  const int status = ::pclose(pipe);
  return WIFEXITED(status) ? WEXITSTATUS(status) : 255;
}

std::string Trim(const std::string& text) {
  const size_t begin = text.find_first_not_of(" \t\r\n");
  if (begin == std::string::npos) return "";
  const size_t end = text.find_last_not_of(" \t\r\n");
  return text.substr(begin, end - begin + 1);
}

// sbatch --parsable prints "<id>" or "<id>;<cluster>".
std::string Submit(const SlurmOptions& slurm, const std::vector<std::string>& args,
                   const std::string& script) {
  std::string command = ShellQuote(SlurmCommand(slurm, "sbatch")) + " --parsable";
  for (const std::string& arg : args) command += " " + ShellQuote(arg);
  command += " " + ShellQuote(script);
  std::string output;
  const int rc = RunShell(command, &output);
  const std::string id = Trim(output.substr(0, output.find(';')));
  if (rc != 0 || id.empty() || id.find_first_not_of("0123456789") != std::string::npos) {
    throw std::runtime_error("sbatch failed (" + command + "): " + Trim(output));
  }
  return id;
}

std::vector<std::string> CommonSbatchArgs(const SlurmOptions& slurm) {
  std::vector<std::string> args;
  if (!slurm.partition.empty()) args.push_back("--partition=" + slurm.partition);
  if (!slurm.time_limit.empty()) args.push_back("--time=" + slurm.time_limit);
  return args;
}

int NextSubmissionNumber(const std::string& slurm_dir) {
  int number = 0;
  std::error_code error;
  while (fs::exists(slurm_dir + "/list-" + std::to_string(number) + ".json", error)) ++number;
  return number;
}

// Asks scontrol about a job until it has ended; returns its exit code, or -1 when the
// scheduler no longer knows it (then the caller relies on what the job wrote).
int WaitForJob(const SlurmOptions& slurm, const std::string& job_id) {
  const std::string command =
      ShellQuote(SlurmCommand(slurm, "scontrol")) + " show job -o " + ShellQuote(job_id);
  while (true) {
    std::string output;
    const int rc = RunShell(command, &output);
    if (rc != 0) return -1;
    const size_t state_at = output.find("JobState=");
    if (state_at == std::string::npos) return -1;
    const std::string state =
        output.substr(state_at + 9, output.find_first_of(" \n", state_at) - state_at - 9);
    if (state != "PENDING" && state != "RUNNING" && state != "CONFIGURING" &&
        state != "COMPLETING" && state != "SUSPENDED" && state != "REQUEUED" &&
        state != "RESIZING") {
      const size_t exit_at = output.find("ExitCode=");
      int code = state == "COMPLETED" ? 0 : 1;
      if (exit_at != std::string::npos) code = std::atoi(output.c_str() + exit_at + 9);
      if (state != "COMPLETED" && code == 0) code = 1;
      LOG(INFO) << "batch: merge job " << job_id << " ended: " << state;
      return code;
    }
    std::this_thread::sleep_for(std::chrono::duration<double>(slurm.poll_interval_s));
  }
}

BatchResult RunSlurm(const BatchOptions& options, const Plan& plan,
                     const std::string& output_dir) {
  const SlurmOptions& slurm = options.slurm;
  const std::string slurm_dir = output_dir + "/.pavemap/slurm";
  CreateDirectories(slurm_dir);
  const int number = NextSubmissionNumber(slurm_dir);
  const std::string tag = std::to_string(number);

  // The list is written once, before submission: task index -> unit, never re-derived.
  nlohmann::ordered_json list;
  list["run_id"] = plan.run_id;
  list["output_dir"] = output_dir;
  list["binary"] = options.pavemap_binary;
  list["threads"] = slurm.cpus_per_flight;
  list["force"] = options.force;
  list["units"] = nlohmann::ordered_json::array();
  for (const BatchUnit& unit : plan.units) {
    if (!unit.finished_before) list["units"].push_back(UnitToJson(unit));
  }
  const std::string list_path = slurm_dir + "/list-" + tag + ".json";
  WriteJsonFile(list_path, list);

  BatchResult result;
  result.num_units = static_cast<int>(plan.units.size());
  result.num_submitted = static_cast<int>(list["units"].size());
  std::vector<std::string> merge_args = CommonSbatchArgs(slurm);
  merge_args.push_back("--job-name=pavemap-merge");
  merge_args.push_back("--output=" + slurm_dir + "/merge-%j.out");
  merge_args.push_back("--cpus-per-task=1");

  if (result.num_submitted > 0) {
    const std::string array_script = slurm_dir + "/array-" + tag + ".sbatch";
    WriteFileAtomically(array_script,
                        "#!/bin/bash\n"
                        "# pavemap batch: one array task per unfinished flight of " +
                            list_path + "\nexec " + ShellQuote(options.pavemap_binary) +
                            " batch-task " + ShellQuote(list_path) +
                            " \"$SLURM_ARRAY_TASK_ID\"\n");
    std::vector<std::string> args = CommonSbatchArgs(slurm);
    args.push_back("--job-name=pavemap-flights");
    args.push_back("--array=0-" + std::to_string(result.num_submitted - 1));
    args.push_back("--cpus-per-task=" + std::to_string(slurm.cpus_per_flight));
    if (!slurm.mem.empty()) args.push_back("--mem=" + slurm.mem);
    args.push_back("--output=" + slurm_dir + "/%A_%a.out");
    result.array_job_id = Submit(slurm, args, array_script);
    merge_args.push_back("--dependency=afterany:" + result.array_job_id);
  }
  const std::string merge_script = slurm_dir + "/merge-" + tag + ".sbatch";
  WriteFileAtomically(merge_script, "#!/bin/bash\n# pavemap batch: merge of " + output_dir +
                                        "\nexec " + ShellQuote(options.pavemap_binary) +
                                        " batch-merge " + ShellQuote(output_dir) + "\n");
  result.merge_job_id = Submit(slurm, merge_args, merge_script);
  std::printf("pavemap batch: submitted %d flight task(s) as job array %s, merge job %s\n",
              result.num_submitted,
              result.array_job_id.empty() ? "(none)" : result.array_job_id.c_str(),
              result.merge_job_id.c_str());
  std::fflush(stdout);

  if (!slurm.wait) return result;
  const int merge_code = WaitForJob(slurm, result.merge_job_id);
  BatchResult merged;
  try {
    const nlohmann::json report = ReadJsonFile(output_dir + "/batch_report.json");
    if (report.value("run_id", std::string()) == plan.run_id) {
      merged.num_units = report.value("num_units", 0);
      merged.num_ok = report.value("num_ok", 0);
      merged.num_reused = report.value("num_reused", 0);
      merged.num_failed = report.value("num_failed", 0);
      merged.exit_code = report.value("exit_code", 1);
    } else {
      merged.exit_code = 1;
      LOG(ERROR) << "batch: the merge job did not write " << output_dir << "/batch_report.json";
    }
  } catch (const InputError& error) {
    merged.exit_code = 1;
    LOG(ERROR) << "batch: " << error.what();
  }
  if (merge_code > 0) merged.exit_code = merge_code;
  merged.num_submitted = result.num_submitted;
  merged.array_job_id = result.array_job_id;
  merged.merge_job_id = result.merge_job_id;
  return merged;
}

}  // namespace

const char* ToString(BatchExecutor executor) {
  switch (executor) {
    case BatchExecutor::kLocal:
      return "local";
    case BatchExecutor::kSlurm:
      return "slurm";
  }
  return "?";
}

BatchExecutor ParseBatchExecutor(const std::string& name, const std::string& context) {
  if (name == "local") return BatchExecutor::kLocal;
  if (name == "slurm") return BatchExecutor::kSlurm;
  throw InputError(context + ": unknown executor '" + name + "' (expected local or slurm)");
}

void SlurmOptions::Check() const {
  if (cpus_per_flight < 1) throw InputError("batch: --cpus-per-flight must be at least 1");
  if (!(poll_interval_s > 0)) throw InputError("batch: the Slurm poll interval must be > 0");
}

void BatchOptions::Check() const {
  if (root_dir.empty()) throw InputError("batch: the root directory is required");
  if (output_dir.empty()) throw InputError("batch: the output directory (-o) is required");
  if (jobs < 1) throw InputError("batch: --jobs must be at least 1");
  if (threads_per_flight < 0) throw InputError("batch: --threads must be >= 0");
  if (pavemap_binary.empty()) throw InputError("batch: the pavemap binary is not known");
  std::error_code error;
  if (!fs::is_directory(root_dir, error)) ThrowInputError(root_dir, "is not a directory");
  config.Check();
  slurm.Check();
}

std::vector<BatchFlight> DiscoverFlights(const std::string& root_dir,
                                         const std::string& exclude_dir) {
  const fs::path root = fs::absolute(root_dir).lexically_normal();
  const fs::path exclude =
      exclude_dir.empty() ? fs::path() : fs::absolute(exclude_dir).lexically_normal();
  std::vector<BatchFlight> flights;
  std::error_code error;
  if (!fs::is_directory(root, error)) ThrowInputError(root_dir, "is not a directory");
  if (DetectFlightLayout(root.string()) != FlightLayout::kAuto) {
    flights.push_back({root.filename().string(), root.string()});
    return flights;
  }
  for (fs::recursive_directory_iterator it(root, fs::directory_options::skip_permission_denied,
                                           error),
       end;
       !error && it != end; it.increment(error)) {
    if (!it->is_directory(error)) continue;
    const fs::path path = it->path().lexically_normal();
    const std::string base = path.filename().string();
    if ((!base.empty() && base[0] == '.') || (!exclude.empty() && path == exclude)) {
      it.disable_recursion_pending();
      continue;
    }
    if (DetectFlightLayout(path.string()) != FlightLayout::kAuto) {
      flights.push_back({fs::relative(path, root).generic_string(), path.string()});
      it.disable_recursion_pending();  // a flight's own folders are not flights
    }
  }
  if (error) ThrowInputError(root_dir, "cannot list: " + error.message());
  std::sort(flights.begin(), flights.end(),
            [](const BatchFlight& a, const BatchFlight& b) { return a.name < b.name; });
  return flights;
}

BatchResult RunBatch(const BatchOptions& options) {
  options.Check();
  const std::string output_dir = Absolute(options.output_dir);
  CreateDirectories(output_dir);
  const Plan plan = MakePlan(options, output_dir);
  if (options.executor == BatchExecutor::kSlurm) return RunSlurm(options, plan, output_dir);
  RunLocal(options, plan);
  return RunBatchMerge(output_dir);
}

BatchResult RunBatchMerge(const std::string& output_dir_in) {
  const std::string output_dir = Absolute(output_dir_in);
  const Plan plan = ReadPlan(output_dir);
  BatchResult result;
  result.num_units = static_cast<int>(plan.units.size());

  nlohmann::ordered_json units = nlohmann::ordered_json::array();
  std::vector<std::string> eval_dirs;
  long total_frames = 0;
  double total_wall_s = 0.0;
  int num_with_input_warnings = 0;
  int num_with_tracking_gaps = 0;
  for (const BatchUnit& unit : plan.units) {
    nlohmann::ordered_json j;
    j["name"] = unit.name;
    j["flight"] = unit.flight;
    j["method"] = unit.method;
    j["flight_dir"] = unit.flight_dir;
    j["output_dir"] = unit.output_dir;
    j["num_frames"] = unit.num_frames;
    RunStatus run;
    const bool ran = ReadRunStatus(unit, plan.run_id, &run);
    std::string reason;
    const bool finished = !unit.fingerprint.empty() &&
                          IsReconstructionFinished(unit.output_dir, unit.config_hash, unit.method,
                                                   unit.fingerprint, &reason);
    if (finished) {
      ++result.num_ok;
      j["status"] = "ok";
      j["reused"] = unit.finished_before;
      if (unit.finished_before) ++result.num_reused;
      const nlohmann::ordered_json health = UnitHealth(unit.output_dir + "/report.json");
      for (const auto& [key, value] : health.items()) j[key] = value;
      if (j["input_warnings"].get<size_t>() > 0) ++num_with_input_warnings;
      if (j["tracking_gaps"].get<size_t>() > 0) ++num_with_tracking_gaps;
      std::error_code error;
      if (fs::exists(unit.output_dir + "/eval/metrics.json", error)) {
        eval_dirs.push_back(unit.output_dir + "/eval");
      }
    } else {
      ++result.num_failed;
      j["status"] = "failed";
      if (ran) {
        j["error"] = run.exit_code == 0 ? "exited 0 without a complete report.json (" + reason + ")"
                                        : run.description + ": " + ErrorFromLog(run.log);
      } else if (unit.finished_before) {
        j["error"] = "finished before, but its report no longer matches (" + reason + ")";
      } else {
        j["error"] = "no exit status recorded: the run was killed (by the scheduler, a time "
                     "or memory limit, or a signal) before it ended; see the log";
      }
    }
    if (ran) {
      j["exit_code"] = run.exit_code;
      j["wall_s"] = run.wall_s;
      j["log"] = run.log;
      if (!run.job_id.empty()) {
        j["slurm_job_id"] = run.job_id;
        j["slurm_task_id"] = run.task_id;
      }
      if (finished) {
        total_frames += unit.num_frames;
        total_wall_s += run.wall_s;
      }
    } else if (plan.executor == "slurm" && !unit.finished_before) {
      // The task may have died before recording its status: point at whatever logs it left.
      nlohmann::ordered_json logs = nlohmann::ordered_json::array();
      std::error_code error;
      if (fs::is_directory(unit.output_dir, error)) {
        std::vector<std::string> found;
        for (const auto& entry : fs::directory_iterator(unit.output_dir, error)) {
          const std::string name = entry.path().filename().string();
          if (name.rfind("slurm-", 0) == 0) found.push_back(entry.path().string());
        }
        std::sort(found.begin(), found.end());
        for (const std::string& path : found) logs.push_back(path);
      }
      j["logs"] = logs;
    }
    units.push_back(j);
  }

  const std::vector<std::string> summary_files =
      WriteBatchSummary(output_dir, eval_dirs, AttentionSection(units));

  result.exit_code = result.num_failed > 0 ? 1 : 0;
  nlohmann::ordered_json report;
  report["run_id"] = plan.run_id;
  report["root_dir"] = plan.root_dir;
  report["output_dir"] = output_dir;
  report["executor"] = plan.executor;
  report["merged"] = NowUtc();
  report["num_units"] = result.num_units;
  report["num_ok"] = result.num_ok;
  report["num_reused"] = result.num_reused;
  report["num_failed"] = result.num_failed;
  report["num_with_input_warnings"] = num_with_input_warnings;
  report["num_with_tracking_gaps"] = num_with_tracking_gaps;
  report["exit_code"] = result.exit_code;
  report["frames_run"] = total_frames;
  report["unit_wall_s_sum"] = total_wall_s;
  report["summary_files"] = summary_files;
  report["units"] = units;
  WriteJsonFile(output_dir + "/batch_report.json", report);
  LOG(INFO) << "batch: " << result.num_ok << "/" << result.num_units << " ok ("
            << result.num_reused << " reused), " << result.num_failed << " failed; "
            << num_with_input_warnings << " with input warnings, " << num_with_tracking_gaps
            << " with tracking gaps; report " << output_dir << "/batch_report.json";
  return result;
}

int RunBatchTask(const std::string& list_path, int index) {
  const nlohmann::json list = ReadJsonFile(list_path);
  BatchUnit unit;
  std::string run_id, binary;
  int threads = 1;
  bool force = false;
  try {
    const nlohmann::json& units = list.at("units");
    if (index < 0 || index >= static_cast<int>(units.size())) {
      ThrowInputError(list_path, "task index " + std::to_string(index) + " is outside 0.." +
                                     std::to_string(static_cast<int>(units.size()) - 1));
    }
    unit = UnitFromJson(units[index], list_path);
    run_id = list.at("run_id").get<std::string>();
    binary = list.at("binary").get<std::string>();
    threads = list.at("threads").get<int>();
    force = list.at("force").get<bool>();
  } catch (const nlohmann::json::exception& error) {
    ThrowInputError(list_path, std::string("malformed task list: ") + error.what());
  }
  const char* job = std::getenv("SLURM_ARRAY_JOB_ID");
  const char* task = std::getenv("SLURM_ARRAY_TASK_ID");
  RunStatus run;
  run.run_id = run_id;
  run.job_id = job != nullptr ? job : "";
  run.task_id = task != nullptr ? task : std::to_string(index);
  CreateDirectories(unit.output_dir);
  run.log = unit.output_dir + "/slurm-" + (job != nullptr ? run.job_id : "local") + "_" +
            run.task_id + ".log";
  LOG(INFO) << "batch-task " << index << ": " << unit.name << " -> " << run.log;
  const Timer timer;
  const pid_t pid = SpawnChild(ReconstructArgv(binary, unit, threads, force), run.log);
  int status = 0;
  while (::waitpid(pid, &status, 0) < 0) {
    if (errno != EINTR) throw std::runtime_error("batch-task: waitpid failed");
  }
  run.exit_code = ExitCodeOf(status);
  run.description = ExitDescription(status);
  run.wall_s = timer.ElapsedSeconds();
  WriteRunStatus(unit, run);
  LOG(INFO) << "batch-task " << index << ": " << unit.name << " " << run.description;
  return run.exit_code;
}

}  // namespace pavemap
