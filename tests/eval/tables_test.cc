#include "eval/tables.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <sstream>

#include "core/error.h"

namespace pavemap {
namespace {

ErrorStatistics Stats(double mean, double median, double rmse, double sd) {
  ErrorStatistics s;
  s.mean = mean;
  s.median = median;
  s.rmse = rmse;
  s.sd = sd;
  s.min = 0.0;
  s.max = 10.0;
  s.count = 100;
  return s;
}

std::string LineStartingWith(const std::string& text, const std::string& prefix) {
  std::istringstream lines(text);
  std::string line;
  while (std::getline(lines, line)) {
    if (line.rfind(prefix, 0) == 0) return line;
  }
  return "";
}

// An empty cell ("–") is explained under the table, with the metric's own reason when it has
// one; a table without empty cells says nothing of it.
TEST(TablesTest, EmptyCellsAreExplainedUnderTheTable) {
  MetricTable full("RPE translation", "m");
  full.set_empty_note("Too short for the pair distance.");
  full.Add("long", "ours", Stats(0.1, 0.1, 0.1, 0.01));
  EXPECT_EQ(full.ToMarkdown().find("no samples"), std::string::npos);

  MetricTable partly_empty = full;
  partly_empty.Add("short", "ours", ErrorStatistics());  // count 0
  EXPECT_EQ(LineStartingWith(partly_empty.ToMarkdown(), "| short |"),
            "| short | – | – | – | – |");
  EXPECT_EQ(LineStartingWith(partly_empty.ToMarkdown(), "–:"),
            "–: no samples. Too short for the pair distance.");

  MetricTable no_note("ATE", "m");
  no_note.Add("short", "ours", ErrorStatistics());
  EXPECT_EQ(LineStartingWith(no_note.ToMarkdown(), "–:"), "–: no samples.");
}

// The paper's Table I (ATE): per-dataset rows in, its Total row out.
TEST(TablesTest, ReproducesPaperTableITotalRow) {
  MetricTable table("ATE", "m");
  table.Add("Dataset 1", "ORB-SLAM2", Stats(1.657, 1.612, 1.790, 0.677));
  table.Add("Dataset 1", "Ours", Stats(1.462, 1.268, 1.657, 0.779));
  table.Add("Dataset 2", "ORB-SLAM2", Stats(4.693, 4.575, 5.289, 2.436));
  table.Add("Dataset 2", "Ours", Stats(2.396, 2.311, 2.632, 1.090));
  EXPECT_EQ(LineStartingWith(table.ToMarkdown(), "| Total |"),
            "| Total | 3.175 | 3.094 | 3.540 | 1.557 | 1.929 | 1.790 | 2.145 | 0.935 |");
  EXPECT_EQ(LineStartingWith(table.ToMarkdown(), "| Dataset 2 |"),
            "| Dataset 2 | 4.693 | 4.575 | 5.289 | 2.436 | 2.396 | 2.311 | 2.632 | 1.090 |");
  const std::string latex = table.ToLatex();
  EXPECT_NE(latex.find("Total & 3.175 & 3.094 & 3.540 & 1.557 & 1.929 & 1.790 & 2.145 & 0.935"),
            std::string::npos)
      << latex;
  EXPECT_NE(latex.find("\\multicolumn{4}{c|}{\\textbf{ORB-SLAM2}}"), std::string::npos);
  EXPECT_NEAR(table.Total("Ours").mean, 1.929, 1e-12);
  EXPECT_EQ(table.Total("Ours").count, 200);
}

// Table II (RDE): the "Ours" Total reproduces; the paper's ORB-SLAM2 Total (0.149, …, 0.238,
// 0.177) does not follow from its own rows (mean (0.160 + 0.159) / 2 = 0.1595), a typo in
// the paper; we print what the rows give.
TEST(TablesTest, PaperTableIIOursTotalAndTheOrbSlamTypo) {
  MetricTable table("RDE", "m");
  table.Add("Dataset 1", "ORB-SLAM2", Stats(0.160, 0.109, 0.230, 0.166));
  table.Add("Dataset 1", "Ours", Stats(0.116, 0.072, 0.186, 0.146));
  table.Add("Dataset 2", "ORB-SLAM2", Stats(0.159, 0.103, 0.244, 0.185));
  table.Add("Dataset 2", "Ours", Stats(0.119, 0.071, 0.205, 0.167));
  EXPECT_EQ(LineStartingWith(table.ToMarkdown(), "| Total |"),
            "| Total | 0.160 | 0.106 | 0.237 | 0.176 | 0.118 | 0.072 | 0.196 | 0.157 |");
}

TEST(TablesTest, PooledIsExactFromSamplesAndFromMoments) {
  const std::vector<double> a = {1.0, 2.0, 3.0};
  const std::vector<double> b = {10.0};
  MetricTable with_samples("ATE", "m");
  with_samples.Add("f1", "m", ComputeStatistics(a), &a);
  with_samples.Add("f2", "m", ComputeStatistics(b), &b);
  const ErrorStatistics pooled = with_samples.Pooled("m");
  const ErrorStatistics all = ComputeStatistics({1.0, 2.0, 3.0, 10.0});
  EXPECT_DOUBLE_EQ(pooled.mean, all.mean);
  EXPECT_DOUBLE_EQ(pooled.median, all.median);
  EXPECT_DOUBLE_EQ(pooled.sd, all.sd);
  EXPECT_EQ(pooled.count, 4);
  // Total is the mean of flights, not of samples: (2 + 10) / 2.
  EXPECT_DOUBLE_EQ(with_samples.Total("m").mean, 6.0);

  MetricTable without("ATE", "m");
  without.Add("f1", "m", ComputeStatistics(a));
  without.Add("f2", "m", ComputeStatistics(b));
  const ErrorStatistics moments = without.Pooled("m");
  EXPECT_NEAR(moments.mean, all.mean, 1e-12);
  EXPECT_NEAR(moments.rmse, all.rmse, 1e-12);
  EXPECT_NEAR(moments.sd, all.sd, 1e-12);
  EXPECT_TRUE(std::isnan(moments.median));
  EXPECT_EQ(LineStartingWith(without.ToMarkdown(), "| Pooled |"),
            "| Pooled | 4.000 | – | 5.339 | 3.536 |");
}

TEST(TablesTest, MissingCellsDuplicatesAndCsv) {
  MetricTable table("ATE", "m");
  table.Add("f1", "a", Stats(1.0, 1.0, 1.0, 0.0));
  table.Add("f2", "b", Stats(2.0, 2.0, 2.0, 0.0));
  EXPECT_THROW(table.Add("f1", "a", Stats(1.0, 1.0, 1.0, 0.0)), InputError);
  EXPECT_EQ(LineStartingWith(table.ToMarkdown(), "| f1 |"),
            "| f1 | 1.000 | 1.000 | 1.000 | 0.000 | – | – | – | – |");
  const std::string csv = table.ToCsv();
  EXPECT_EQ(LineStartingWith(csv, "dataset,"),
            "dataset,a_mean_m,a_median_m,a_rmse_m,a_sd_m,a_min_m,a_max_m,a_count,b_mean_m,"
            "b_median_m,b_rmse_m,b_sd_m,b_min_m,b_max_m,b_count");
  EXPECT_EQ(LineStartingWith(csv, "f2,"), "f2,,,,,,,0,2,2,2,0,0,10,100");
}

// Errors against ground truth are millimetres: three decimals of a metre would print 0.000,
// so a table in metres whose values are all below 0.1 m prints in millimetres (Markdown and
// LaTeX); the CSV stays in metres at full precision.
TEST(TablesTest, MillimetreErrorsPrintInMillimetres) {
  MetricTable table("ATE", "m");
  table.Add("f1", "ours", Stats(0.00035, 0.0003, 0.0004, 0.0002));
  table.Add("f2", "ours", Stats(0.0123, 0.011, 0.0145, 0.003));
  EXPECT_EQ(table.DisplayUnit().first, "mm");
  const std::string markdown = table.ToMarkdown();
  EXPECT_EQ(LineStartingWith(markdown, "**ATE"), "**ATE (mm)**");
  EXPECT_EQ(LineStartingWith(markdown, "| f1 |"), "| f1 | 0.350 | 0.300 | 0.400 | 0.200 |");
  EXPECT_EQ(LineStartingWith(markdown, "| f2 |"), "| f2 | 12.300 | 11.000 | 14.500 | 3.000 |");
  EXPECT_NE(table.ToLatex().find("\\textbf{Mean (mm)} & \\textbf{Median (mm)}"), std::string::npos);
  EXPECT_NE(table.ToLatex().find("f1 & 0.350 & 0.300 & 0.400 & 0.200"), std::string::npos);
  EXPECT_EQ(LineStartingWith(table.ToCsv(), "f1,").rfind("f1,0.00035,0.000299999", 0), 0u);

  // One value of 0.1 m or more keeps the table in metres, as the paper prints it; so does
  // another unit.
  table.Add("f3", "ours", Stats(0.1, 0.1, 0.1, 0.0));
  EXPECT_EQ(table.DisplayUnit().first, "m");
  EXPECT_EQ(LineStartingWith(table.ToMarkdown(), "| f1 |"),
            "| f1 | 0.000 | 0.000 | 0.000 | 0.000 |");
  MetricTable rotation("RPE rotation", "deg");
  rotation.Add("f1", "ours", Stats(0.001, 0.001, 0.001, 0.0));
  EXPECT_EQ(rotation.DisplayUnit().first, "deg");

  EXPECT_EQ(FormatLength(0.00035), "0.35 mm");
  EXPECT_EQ(FormatLength(0.240), "0.240 m");
}

TEST(TablesTest, FormatFixedRoundsDecimalHalvesAwayFromZero) {
  EXPECT_EQ(FormatFixed((1.612 + 4.575) / 2.0, 3), "3.094");  // 3.0935 in decimal
  EXPECT_EQ(FormatFixed(0.9345, 3), "0.935");
  EXPECT_EQ(FormatFixed(2.1444, 3), "2.144");
  EXPECT_EQ(FormatFixed(-0.0004, 3), "0.000");
  EXPECT_EQ(FormatFixed(-1.2345, 3), "-1.235");
  EXPECT_EQ(FormatFixed(std::numeric_limits<double>::quiet_NaN(), 3), "–");
}

}  // namespace
}  // namespace pavemap
