#include "core/progress.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <chrono>
#include <thread>

#include "core/timer.h"

namespace pavemap {
namespace {

using ::testing::HasSubstr;
using ::testing::MatchesRegex;

TEST(ProgressTest, LineHasCountsRateAndEta) {
  // 25 of 100 items in 10 s: 2.5/s, 75 left -> 30 s.
  EXPECT_EQ(FormatProgressLine("fuse", 25, 100, 10.0),
            "fuse [25/100] 2.5/s, elapsed 10.0 s, ETA 30.0 s");
  EXPECT_EQ(FormatProgressLine("vo", 100, 100, 4.0), "vo [100/100] 25.0/s, elapsed 4.0 s, ETA 0.0 s");
  // Nothing done yet: no rate to extrapolate from.
  EXPECT_EQ(FormatProgressLine("vo", 0, 100, 1.0), "vo [0/100] elapsed 1.0 s, ETA ?");
  EXPECT_EQ(FormatProgressLine("vo", 3, 100, 0.0), "vo [3/100] elapsed 0.0 s, ETA ?");
  // More done than announced (a total that was an estimate): ETA stays 0, never negative.
  EXPECT_THAT(FormatProgressLine("x", 12, 10, 2.0), HasSubstr("ETA 0.0 s"));
}

TEST(ProgressTest, PrintsAtMostEveryIntervalAndOnceAtTheEnd) {
  ProgressReporter quiet("quiet", 1000, /*interval_s=*/1e6);
  for (long i = 1; i <= 1000; ++i) quiet.Update(i);
  EXPECT_EQ(quiet.num_lines_printed(), 0);
  quiet.Finish();
  quiet.Finish();
  EXPECT_EQ(quiet.num_lines_printed(), 1);
  EXPECT_THAT(quiet.last_line(), MatchesRegex("quiet \\[1000/1000\\] .*ETA 0\\.0 s"));

  ProgressReporter chatty("chatty", 5, /*interval_s=*/0.0);
  for (long i = 1; i <= 5; ++i) chatty.Update(i);
  EXPECT_EQ(chatty.num_lines_printed(), 5);
  EXPECT_THAT(chatty.last_line(), HasSubstr("chatty [5/5]"));
  chatty.Finish();  // the last update was printed: no second "[5/5]" line
  EXPECT_EQ(chatty.num_lines_printed(), 5);
}

TEST(ProgressTest, RateFollowsTheClock) {
  ProgressReporter progress("timed", 10, 0.0);
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  progress.Update(2);
  // 2 items in >= 0.2 s: at most 10/s, and 8 left take at least 0.8 s.
  double rate = 0.0, eta = 0.0;
  ASSERT_EQ(std::sscanf(progress.last_line().c_str(), "timed [2/10] %lf/s, elapsed %*f s, ETA %lf s",
                        &rate, &eta),
            2)
      << progress.last_line();
  EXPECT_LE(rate, 10.0 + 1e-9);
  EXPECT_GT(rate, 1.0);
  EXPECT_NEAR(eta, 8.0 / rate, 0.06);
}

TEST(TimerTest, MeasuresWallTimeAndPeakRss) {
  Timer timer;
  std::this_thread::sleep_for(std::chrono::milliseconds(50));
  EXPECT_GE(timer.ElapsedMs(), 49.0);
  EXPECT_LT(timer.ElapsedSeconds(), 5.0);
  timer.Restart();
  EXPECT_LT(timer.ElapsedMs(), 40.0);
  EXPECT_GT(PeakRssMiB(), 1.0);
}

}  // namespace
}  // namespace pavemap
