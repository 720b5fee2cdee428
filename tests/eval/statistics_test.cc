#include "eval/statistics.h"

#include <gtest/gtest.h>

#include <cmath>
#include <nlohmann/json.hpp>

#include "core/error.h"

namespace pavemap {
namespace {

TEST(StatisticsTest, MatchesHandComputedValues) {
  // errors 1, 2, 3, 4, 10: mean 4, median 3, rmse sqrt(130/5), population sd sqrt(10).
  const ErrorStatistics s = ComputeStatistics({3.0, 10.0, 1.0, 4.0, 2.0});
  EXPECT_EQ(s.count, 5);
  EXPECT_DOUBLE_EQ(s.mean, 4.0);
  EXPECT_DOUBLE_EQ(s.median, 3.0);
  EXPECT_DOUBLE_EQ(s.rmse, std::sqrt(26.0));
  EXPECT_DOUBLE_EQ(s.sd, std::sqrt(10.0));
  EXPECT_DOUBLE_EQ(s.min, 1.0);
  EXPECT_DOUBLE_EQ(s.max, 10.0);
}

TEST(StatisticsTest, EvenCountMedianIsMeanOfMiddlePair) {
  EXPECT_DOUBLE_EQ(ComputeStatistics({4.0, 1.0, 3.0, 2.0}).median, 2.5);
  EXPECT_DOUBLE_EQ(ComputeStatistics({7.0}).median, 7.0);
}

TEST(StatisticsTest, SdIsPopulationNotSample) {
  // {0, 2}: population sd 1, sample sd sqrt(2).
  EXPECT_DOUBLE_EQ(ComputeStatistics({0.0, 2.0}).sd, 1.0);
}

TEST(StatisticsTest, EmptyGivesZeroCountAndNaN) {
  const ErrorStatistics s = ComputeStatistics({});
  EXPECT_EQ(s.count, 0);
  EXPECT_TRUE(std::isnan(s.mean));
  EXPECT_TRUE(std::isnan(s.median));
}

TEST(StatisticsTest, JsonRoundTripKeepsValuesAndNaNAsNull) {
  const ErrorStatistics s = ComputeStatistics({0.5, 1.5, 2.0});
  const nlohmann::json j = StatisticsToJson(s);
  const ErrorStatistics back = StatisticsFromJson(j, "test");
  EXPECT_DOUBLE_EQ(back.mean, s.mean);
  EXPECT_DOUBLE_EQ(back.sd, s.sd);
  EXPECT_EQ(back.count, 3);
  const nlohmann::json empty = StatisticsToJson(ComputeStatistics({}));
  EXPECT_TRUE(empty["mean"].is_null());
  EXPECT_TRUE(std::isnan(StatisticsFromJson(empty, "test").median));
  nlohmann::json bad = j;
  bad["rmse"] = "x";
  EXPECT_THROW(StatisticsFromJson(bad, "test"), InputError);
}

}  // namespace
}  // namespace pavemap
