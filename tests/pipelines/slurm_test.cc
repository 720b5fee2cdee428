// `pavemap batch --executor slurm` against a REAL single-node Slurm cluster started by
// scripts/slurm/local_cluster.sh (munged, slurmctld, slurmd under a temporary directory):
// three short synthetic flights plus one made to fail; the trajectories and the summary tables
// must be byte-identical to a local batch of the same flights, and the failure must be
// reported by the merge job. Skips (with the reason) when Slurm is not installed or the test
// does not run as root.

#include <unistd.h>

#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <nlohmann/json.hpp>

#include "core/timer.h"
#include "io/json_file.h"
#include "pipelines/batch.h"
#include "pipelines/pipeline_test_util.h"
#include "support/test_support.h"

namespace pavemap {
namespace {
namespace fs = std::filesystem;
using testing::ReadTextFile;
using testing::RunCommand;
using testing::TempDir;

std::string SourceDir() {
  const char* env = std::getenv("PAVEMAP_SOURCE_DIR");
  return env != nullptr ? env : fs::current_path().string();
}

class SlurmTest : public ::testing::Test {
 protected:
  void SetUp() override {
    std::string output;
    if (RunCommand("command -v sbatch && test -x /usr/sbin/slurmctld && test -x /usr/sbin/slurmd "
                   "&& test -x /usr/sbin/munged",
                   &output) != 0) {
      GTEST_SKIP() << "Slurm is not installed (scripts/install_deps.sh --with-slurm installs "
                      "slurm-wlm and munge); skipping";
    }
    if (::geteuid() != 0) GTEST_SKIP() << "the local Slurm cluster needs root; skipping";
    cluster_dir_ = state_.File("cluster");
    env_ = "PAVEMAP_SLURM_DIR=" + cluster_dir_ + " PAVEMAP_SLURM_PORT=6917 ";
    const int rc = RunCommand(env_ + SourceDir() + "/scripts/slurm/local_cluster.sh start", &output);
    ASSERT_EQ(rc, 0) << output;
    started_ = true;
    ::setenv("SLURM_CONF", (cluster_dir_ + "/slurm.conf").c_str(), 1);
  }
  void TearDown() override {
    if (!started_) return;
    std::string output;
    EXPECT_EQ(RunCommand(env_ + SourceDir() + "/scripts/slurm/local_cluster.sh stop", &output), 0)
        << output;
    ::unsetenv("SLURM_CONF");
  }

  TempDir state_;
  std::string cluster_dir_;
  std::string env_;
  bool started_ = false;
};

TEST_F(SlurmTest, SameResultsAsALocalBatchAndTheFailureIsReported) {
  TempDir dir;
  testing::CopyTree(testing::SyntheticTestFlight(31, 1.0), dir.File("root/f1"));
  testing::CopyTree(testing::SyntheticTestFlight(32, 1.0), dir.File("root/f2"));
  testing::CopyTree(testing::SyntheticTestFlight(33, 1.0), dir.File("root/f3"));
  testing::CopyTree(testing::SyntheticTestFlight(31, 1.0), dir.File("root/f4_broken"));
  testing::WriteTextFile(dir.File("root/f4_broken/calibration.json"), "{\"fx\": ");

  BatchOptions local;
  local.root_dir = dir.File("root");
  local.output_dir = dir.File("local");
  local.jobs = 2;
  local.threads_per_flight = 1;
  local.pavemap_binary = testing::PavemapBinary();
  const Timer local_timer;
  const BatchResult local_result = RunBatch(local);
  const double local_s = local_timer.ElapsedSeconds();
  EXPECT_EQ(local_result.num_ok, 3);
  EXPECT_EQ(local_result.num_failed, 1);

  BatchOptions slurm = local;
  slurm.output_dir = dir.File("slurm");
  slurm.executor = BatchExecutor::kSlurm;
  slurm.slurm.wait = true;
  slurm.slurm.cpus_per_flight = 1;
  slurm.slurm.time_limit = "00:10:00";
  slurm.slurm.poll_interval_s = 0.5;
  const Timer slurm_timer;
  const BatchResult result = RunBatch(slurm);
  const double slurm_s = slurm_timer.ElapsedSeconds();
  std::printf("wall time: local executor %.1f s, slurm executor %.1f s (4 flights)\n", local_s,
              slurm_s);
  EXPECT_FALSE(result.array_job_id.empty());
  EXPECT_FALSE(result.merge_job_id.empty());
  EXPECT_EQ(result.num_submitted, 4);
  EXPECT_EQ(result.num_ok, 3);
  EXPECT_EQ(result.num_failed, 1);
  EXPECT_NE(result.exit_code, 0);

  for (const char* flight : {"f1", "f2", "f3"}) {
    for (const char* file : {"trajectory.tum", "keyframes.tum", "trajectory_enu.tum"}) {
      const std::string name = std::string(flight) + "/" + file;
      ASSERT_TRUE(fs::exists(dir.File("slurm/" + name))) << name;
      EXPECT_EQ(ReadTextFile(dir.File("slurm/" + name)), ReadTextFile(dir.File("local/" + name)))
          << name;
    }
  }
  for (const char* file : {"summary.md", "summary.csv", "summary.tex", "summary_rde.csv"}) {
    EXPECT_EQ(ReadTextFile(dir.File(std::string("slurm/") + file)),
              ReadTextFile(dir.File(std::string("local/") + file)))
        << file;
  }

  // The merge job collected the failure, its exit code and its Slurm log.
  const nlohmann::json report = ReadJsonFile(dir.File("slurm/batch_report.json"));
  EXPECT_EQ(report["executor"], "slurm");
  bool found = false;
  for (const nlohmann::json& unit : report["units"]) {
    if (unit["name"] != "f4_broken") {
      EXPECT_EQ(unit["status"], "ok") << unit["name"];
      continue;
    }
    found = true;
    EXPECT_EQ(unit["status"], "failed");
    EXPECT_EQ(unit["exit_code"], 1);
    EXPECT_NE(unit["error"].get<std::string>().find("calibration.json"), std::string::npos)
        << unit["error"];
    const std::string log = unit["log"].get<std::string>();
    EXPECT_NE(log.find("/f4_broken/slurm-" + result.array_job_id + "_"), std::string::npos) << log;
    EXPECT_TRUE(fs::exists(log));
    EXPECT_EQ(unit["slurm_job_id"], result.array_job_id);
  }
  EXPECT_TRUE(found);

  // Resubmitting skips the finished flights: only the broken one is submitted again.
  const BatchResult again = RunBatch(slurm);
  EXPECT_EQ(again.num_submitted, 1);
  EXPECT_EQ(again.num_reused, 3);
  EXPECT_EQ(again.num_failed, 1);
  const nlohmann::json list = ReadJsonFile(dir.File("slurm/.pavemap/slurm/list-1.json"));
  ASSERT_EQ(list["units"].size(), 1u);
  EXPECT_EQ(list["units"][0]["name"], "f4_broken");
}

}  // namespace
}  // namespace pavemap
