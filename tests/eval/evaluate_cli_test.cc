// `pavemap evaluate` through the binary: exit codes, one-line messages, files, --merge.

#include <gtest/gtest.h>

#include <filesystem>
#include <nlohmann/json.hpp>

#include "io/json_file.h"
#include "io/trajectory_io.h"
#include "support/test_support.h"
#include "synthetic_trajectories.h"

namespace pavemap {
namespace {

// Ground-truth poses as the reference (TUM, like a synthetic flight's groundtruth/poses.tum)
// and an estimate that is the truth moved into another frame.
void WriteInputs(const testing::TempDir& temp) {
  const std::vector<StampedPose> truth = testing::MakeFlight(30.0, 10.0);
  std::filesystem::create_directories(temp.File("flight/groundtruth"));
  WriteTumTrajectory(temp.File("flight/groundtruth/poses.tum"), truth);
  const Rigid3d world_from_enu = truth.front().pose.Inverse();
  std::vector<StampedPose> estimate = truth;
  for (StampedPose& p : estimate) p.pose = world_from_enu * p.pose;
  WriteTumTrajectory(temp.File("ours.tum"), estimate);
}

TEST(EvaluateCliTest, EvaluatesMergesAndReportsBadInput) {
  testing::TempDir temp;
  WriteInputs(temp);
  const std::string binary = testing::PavemapBinary();
  std::string output;
  const std::string evaluate = binary + " evaluate --flight " + temp.File("flight") +
                               " --estimate ours=" + temp.File("ours.tum") +
                               " --no-plots --rde-delta 5 -o ";
  ASSERT_EQ(testing::RunCommand(evaluate + temp.File("eval1"), &output), 0) << output;
  const nlohmann::json metrics = ReadJsonFile(temp.File("eval1/metrics.json"));
  EXPECT_EQ(metrics["flight"], "flight");
  EXPECT_EQ(metrics["reference"]["kind"], "poses");
  EXPECT_EQ(metrics["options"]["rde_delta"], 5.0);
  EXPECT_LT(metrics["estimates"][0]["metrics"]["ate_3d"]["max"].get<double>(), 1e-6);
  EXPECT_TRUE(metrics["estimates"][0]["metrics"].contains("rpe_translation"));

  ASSERT_EQ(testing::RunCommand(evaluate + temp.File("eval2") + " --name other", &output), 0)
      << output;
  ASSERT_EQ(testing::RunCommand(binary + " evaluate --merge " + temp.File("eval1") + " " +
                                    temp.File("eval2") + " -o " + temp.File("merged"),
                                &output),
            0)
      << output;
  const std::string table = testing::ReadTextFile(temp.File("merged/table_ate_horizontal.md"));
  EXPECT_NE(table.find("| flight |"), std::string::npos) << table;
  EXPECT_NE(table.find("| other |"), std::string::npos) << table;
  EXPECT_NE(table.find("| Total |"), std::string::npos) << table;

  // Bad input: exit code 1 and a one-line message naming the file.
  testing::WriteTextFile(temp.File("broken.tum"), "0.0 1 2 3 0 0 0 1\n0.1 1 2 nan 0 0 0 1\n");
  const int code = testing::RunCommand(binary + " evaluate --flight " + temp.File("flight") +
                                           " --estimate x=" + temp.File("broken.tum") +
                                           " --no-plots -o " + temp.File("eval3"),
                                       &output);
  EXPECT_EQ(code, 1) << output;
  EXPECT_NE(output.find("broken.tum:2"), std::string::npos) << output;
  EXPECT_EQ(testing::RunCommand(binary + " evaluate --estimate bad -o " + temp.File("eval4") +
                                    " --reference " + temp.File("flight/groundtruth/poses.tum"),
                                &output),
            1)
      << output;
  EXPECT_NE(output.find("NAME=FILE"), std::string::npos) << output;
}

}  // namespace
}  // namespace pavemap
