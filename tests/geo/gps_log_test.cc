#include "geo/gps_log.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>

#include "core/error.h"
#include "support/test_support.h"

namespace pavemap {
namespace {

using ::testing::HasSubstr;
using testing::TempDir;
using testing::WriteTextFile;

const char kHeader[] = "timestamp_s,latitude_deg,longitude_deg,altitude_m\n";

std::string StrictError(const std::string& rows, const char* header = kHeader) {
  TempDir dir;
  WriteTextFile(dir.File("gps.csv"), header + rows);
  try {
    ReadGpsCsv(dir.File("gps.csv"), BadInputPolicy::kStrict, nullptr);
  } catch (const InputError& error) {
    const std::string message = error.what();
    // Strip the temporary directory so expectations can be literal.
    return message.substr(message.find("gps.csv"));
  }
  return "(no error)";
}

TEST(GpsLogTest, ReadsFixesWithOptionalSigmas) {
  TempDir dir;
  WriteTextFile(dir.File("gps.csv"),
                "timestamp_s,latitude_deg,longitude_deg,altitude_m,horizontal_sigma_m,"
                "vertical_sigma_m\n"
                "0.0,48.1,11.5,520.0,0.02,0.05\n"
                "0.2,48.1000001,11.5000002,520.5,,\n");
  std::vector<InputWarning> warnings;
  const std::vector<GpsFix> fixes =
      ReadGpsCsv(dir.File("gps.csv"), BadInputPolicy::kStrict, &warnings);
  ASSERT_EQ(fixes.size(), 2u);
  EXPECT_TRUE(warnings.empty());
  EXPECT_DOUBLE_EQ(fixes[0].horizontal_sigma_m, 0.02);
  EXPECT_DOUBLE_EQ(fixes[0].vertical_sigma_m, 0.05);
  EXPECT_LT(fixes[1].horizontal_sigma_m, 0.0);  // not given
  EXPECT_DOUBLE_EQ(fixes[1].latitude_deg, 48.1000001);
  EXPECT_DOUBLE_EQ(fixes[1].altitude_m, 520.5);
  EXPECT_EQ(fixes[1].line, 3);
}

TEST(GpsLogTest, WriteThenReadRoundTrips) {
  TempDir dir;
  std::vector<GpsFix> fixes(3);
  for (int i = 0; i < 3; ++i) {
    fixes[i].timestamp_s = 0.1 * i;
    fixes[i].latitude_deg = -33.8 + 1e-6 * i;
    fixes[i].longitude_deg = 151.2 - 2e-6 * i;
    fixes[i].altitude_m = 40 + i;
    fixes[i].horizontal_sigma_m = 0.5;
    fixes[i].vertical_sigma_m = 1.0;
  }
  WriteGpsCsv(dir.File("gps.csv"), fixes);
  const std::vector<GpsFix> read = ReadGpsCsv(dir.File("gps.csv"), BadInputPolicy::kStrict, nullptr);
  ASSERT_EQ(read.size(), 3u);
  for (int i = 0; i < 3; ++i) {
    EXPECT_NEAR(read[i].latitude_deg, fixes[i].latitude_deg, 1e-10);
    EXPECT_NEAR(read[i].longitude_deg, fixes[i].longitude_deg, 1e-10);
    EXPECT_NEAR(read[i].altitude_m, fixes[i].altitude_m, 1e-4);
    EXPECT_DOUBLE_EQ(read[i].vertical_sigma_m, 1.0);
  }
}

TEST(GpsLogTest, StrictRejectsEachBadRowNamingTheLine) {
  EXPECT_EQ(StrictError("0.0,48.1,11.5,520\n0.1,forty,11.5,520\n"),
            "gps.csv:3: column 'latitude_deg': expected a finite number, got 'forty'");
  EXPECT_EQ(StrictError("0.0,48.1,11.5,NaN\n"),
            "gps.csv:2: column 'altitude_m': expected a finite number, got 'NaN'");
  EXPECT_EQ(StrictError("nan,48.1,11.5,520\n"),
            "gps.csv:2: column 'timestamp_s': expected a finite number, got 'nan'");
  EXPECT_EQ(StrictError("0.0,-90.0001,11.5,520\n"),
            "gps.csv:2: latitude -90.000100 outside [-90, 90]");
  EXPECT_EQ(StrictError("0.0,48.1,180.25,520\n"),
            "gps.csv:2: longitude 180.250000 outside [-180, 180]");
  EXPECT_EQ(StrictError("1.0,48.1,11.5,520\n0.5,48.1,11.5,520\n"),
            "gps.csv:3: timestamp 0.500000 not after the previous fix's 1.000000 (times must be "
            "sorted)");
  EXPECT_EQ(StrictError("1.0,48.1,11.5,520\n1.0,48.1,11.5,520\n"),
            "gps.csv:3: timestamp 1.000000 not after the previous fix's 1.000000 (times must be "
            "sorted)");
  EXPECT_EQ(StrictError("0.0,48.1,11.5,520,-1\n",
                        "timestamp_s,latitude_deg,longitude_deg,altitude_m,horizontal_sigma_m\n"),
            "gps.csv:2: column 'horizontal_sigma_m': expected a non-negative number");
  EXPECT_EQ(StrictError("0.0,48.1,11.5\n", "timestamp_s,latitude_deg,longitude_deg\n"),
            "gps.csv:1: missing column 'altitude_m' (header is "
            "'timestamp_s,latitude_deg,longitude_deg')");
  EXPECT_EQ(StrictError("0.0,48.1,11.5\n"),
            "gps.csv:2: expected 4 comma-separated values as in the header, got 3");
  // The boundaries themselves are valid.
  EXPECT_EQ(StrictError("0.0,90,180,0\n0.1,-90,-180,0\n"), "(no error)");
}

TEST(GpsLogTest, SkipDropsBadRowsAndRecordsTheirLines) {
  TempDir dir;
  WriteTextFile(dir.File("gps.csv"), std::string(kHeader) +
                                         "0.0,48.1,11.5,520\n"    // 2 ok
                                         "0.1,91.0,11.5,520\n"    // 3 latitude
                                         "0.2,48.1,x,520\n"       // 4 non-numeric
                                         "0.3,48.1,11.5,520\n"    // 5 ok
                                         "0.25,48.1,11.5,520\n"   // 6 unsorted
                                         "0.4,48.1,11.5,520\n");  // 7 ok
  std::vector<InputWarning> warnings;
  const std::vector<GpsFix> fixes = ReadGpsCsv(dir.File("gps.csv"), BadInputPolicy::kSkip, &warnings);
  ASSERT_EQ(fixes.size(), 3u);
  EXPECT_EQ(fixes[0].line, 2);
  EXPECT_EQ(fixes[1].line, 5);
  EXPECT_EQ(fixes[2].line, 7);
  ASSERT_EQ(warnings.size(), 3u);
  EXPECT_EQ(warnings[0].file, dir.File("gps.csv"));
  EXPECT_EQ(warnings[0].line, 3);
  EXPECT_EQ(warnings[0].message, "latitude 91.000000 outside [-90, 90]; row skipped");
  EXPECT_EQ(warnings[1].line, 4);
  EXPECT_THAT(warnings[1].message, HasSubstr("column 'longitude_deg'"));
  EXPECT_EQ(warnings[2].line, 6);
  EXPECT_THAT(warnings[2].message, HasSubstr("not after the previous fix's 0.300000"));
}

TEST(GpsLogTest, WriteReadRoundTripKeepsMissingSigmasMissing) {
  TempDir dir;
  std::vector<GpsFix> written(2);
  written[0].timestamp_s = 0.0;
  written[0].latitude_deg = 22.3364;
  written[0].longitude_deg = 114.2655;
  written[0].altitude_m = 50.0;
  written[1] = written[0];
  written[1].timestamp_s = 0.1;
  written[1].horizontal_sigma_m = 0.7;
  written[1].vertical_sigma_m = 1.2;
  WriteGpsCsv(dir.File("gps.csv"), written);
  const std::vector<GpsFix> read = ReadGpsCsv(dir.File("gps.csv"), BadInputPolicy::kStrict, nullptr);
  ASSERT_EQ(read.size(), 2u);
  EXPECT_LT(read[0].horizontal_sigma_m, 0.0);
  EXPECT_LT(read[0].vertical_sigma_m, 0.0);
  EXPECT_DOUBLE_EQ(read[1].horizontal_sigma_m, 0.7);
  EXPECT_DOUBLE_EQ(read[1].vertical_sigma_m, 1.2);
  EXPECT_NEAR(read[1].latitude_deg, 22.3364, 1e-10);
}

// Fixes at the given times, on lines 2, 3, ... as ReadGpsCsv numbers them.
std::vector<GpsFix> FixesAt(const std::vector<double>& times) {
  std::vector<GpsFix> fixes(times.size());
  for (size_t i = 0; i < times.size(); ++i) {
    fixes[i].timestamp_s = times[i];
    fixes[i].line = static_cast<int>(i) + 2;
  }
  return fixes;
}

// A 10 Hz log with timing jitter, from 0 to `end_s`, without the fixes in (hole_from_s,
// hole_to_s).
std::vector<double> TenHertzTimes(double end_s, double hole_from_s, double hole_to_s) {
  std::vector<double> times;
  for (int i = 0; i * 0.1 <= end_s + 1e-9; ++i) {
    const double t = i * 0.1 + ((i * 7) % 5 - 2) * 0.004;  // +-8 ms jitter
    if (t > hole_from_s && t < hole_to_s) continue;
    times.push_back(std::max(0.0, t));
  }
  return times;
}

TEST(GpsLogTest, GapThresholdIsThreeMedianIntervalsAndAtLeastOneSecond) {
  EXPECT_DOUBLE_EQ(GpsGapThresholdS(FixesAt({})), 1.0);
  EXPECT_DOUBLE_EQ(GpsGapThresholdS(FixesAt({0.0})), 1.0);
  EXPECT_DOUBLE_EQ(GpsGapThresholdS(FixesAt({0.0, 0.1, 0.2, 0.3, 5.0})), 1.0);  // 10 Hz
  EXPECT_DOUBLE_EQ(GpsGapThresholdS(FixesAt({0.0, 1.0, 2.0, 3.0, 9.0})), 3.0);  // 1 Hz
}

TEST(GpsLogTest, GapWarningsNameTheFixAfterEachGap) {
  // 10 Hz: a 2.5 s outage is reported, one dropped fix (0.2 s) is not.
  std::vector<double> times = TenHertzTimes(10.0, 3.0, 5.5);
  times.erase(std::find_if(times.begin(), times.end(), [](double t) { return t > 8.05; }));
  const std::vector<GpsFix> fixes = FixesAt(times);
  const std::vector<InputWarning> warnings = GpsGapWarnings("gps.csv", fixes);
  ASSERT_EQ(warnings.size(), 1u);
  const auto after = std::find_if(fixes.begin(), fixes.end(),
                                  [](const GpsFix& fix) { return fix.timestamp_s > 5.5; });
  EXPECT_EQ(warnings[0].file, "gps.csv");
  EXPECT_EQ(warnings[0].line, after->line);
  EXPECT_THAT(warnings[0].message,
              HasSubstr("GPS gap: no fix for 2.6 s after line " + std::to_string(after->line - 1)));
  EXPECT_THAT(warnings[0].message, HasSubstr("a gap is an interval over 1.00 s"));

  // 1 Hz: one missing fix (2 s) is below 3 median intervals, two missing (3.5 s) are not.
  EXPECT_TRUE(GpsGapWarnings("gps.csv", FixesAt({0, 1, 2, 4, 5, 6})).empty());
  const std::vector<InputWarning> one_hertz =
      GpsGapWarnings("gps.csv", FixesAt({0, 1, 2, 5.5, 6.5, 7.5}));
  ASSERT_EQ(one_hertz.size(), 1u);
  EXPECT_EQ(one_hertz[0].line, 5);
  EXPECT_THAT(one_hertz[0].message, HasSubstr("no fix for 3.5 s after line 4 (2.000 s to 5.500 s"));
}

TEST(GpsLogTest, CoverageWarningsForTheEndsOfTheFlight) {
  const std::vector<GpsFix> fixes = FixesAt(TenHertzTimes(20.0, -1.0, 4.0));  // from 4.1 s
  EXPECT_TRUE(GpsCoverageWarnings("gps.csv", fixes, 3.5, 20.5).empty());
  const std::vector<InputWarning> warnings = GpsCoverageWarnings("gps.csv", fixes, 0.0, 30.0);
  ASSERT_EQ(warnings.size(), 2u);
  EXPECT_EQ(warnings[0].line, fixes.front().line);
  EXPECT_THAT(warnings[0].message, HasSubstr("no GPS fix for the first 4.1 s of the flight"));
  EXPECT_EQ(warnings[1].line, fixes.back().line);
  EXPECT_THAT(warnings[1].message, HasSubstr("no GPS fix for the last 10.0 s of the flight"));
  EXPECT_TRUE(GpsCoverageWarnings("gps.csv", {}, 0.0, 1.0).empty());
}

TEST(GpsLogTest, ReadFlightGpsCsvAppendsGapsAfterTheSkippedRows) {
  TempDir dir;
  WriteTextFile(dir.File("gps.csv"), std::string(kHeader) +
                                         "0.0,48.1,11.5,520\n"  // 2
                                         "0.5,48.1,11.5,520\n"  // 3
                                         "1.0,48.1,x,520\n"     // 4 skipped
                                         "1.0,48.1,11.5,520\n"  // 5
                                         "4.0,48.1,11.5,520\n"  // 6: after a 3 s gap
                                         "4.5,48.1,11.5,520\n");
  std::vector<InputWarning> warnings;
  const std::vector<GpsFix> fixes =
      ReadFlightGpsCsv(dir.File("gps.csv"), BadInputPolicy::kSkip, 0.0, 4.5, &warnings);
  EXPECT_EQ(fixes.size(), 5u);
  ASSERT_EQ(warnings.size(), 2u);
  EXPECT_EQ(warnings[0].line, 4);
  EXPECT_EQ(warnings[1].line, 6);
  EXPECT_THAT(warnings[1].message, HasSubstr("GPS gap: no fix for 3.0 s after line 5"));
  // Under strict the bad row is an error, as with ReadGpsCsv.
  EXPECT_THROW(ReadFlightGpsCsv(dir.File("gps.csv"), BadInputPolicy::kStrict, 0.0, 4.5, &warnings),
               InputError);
  // A log of bad rows only leaves nothing to evaluate against: an error under skip too.
  WriteTextFile(dir.File("gps.csv"), std::string(kHeader) + "0.0,48.1,x,520\n");
  try {
    ReadFlightGpsCsv(dir.File("gps.csv"), BadInputPolicy::kSkip, 0.0, 4.5, &warnings);
    FAIL();
  } catch (const InputError& error) {
    EXPECT_THAT(error.what(), HasSubstr("gps.csv: contains no GPS fixes"));
  }
}

TEST(GpsLogTest, ReadFlightGpsCsvRejectsALogOnAnotherClock) {
  TempDir dir;
  // UNIX time against frames timed from the start of the recording.
  WriteTextFile(dir.File("gps.csv"), std::string(kHeader) +
                                         "1766650000.0,48.1,11.5,520\n"
                                         "1766650000.1,48.1,11.5,520\n");
  std::vector<InputWarning> warnings;
  for (BadInputPolicy policy : {BadInputPolicy::kSkip, BadInputPolicy::kStrict}) {
    try {
      ReadFlightGpsCsv(dir.File("gps.csv"), policy, 0.0, 60.0, &warnings);
      FAIL();
    } catch (const InputError& error) {
      EXPECT_THAT(error.what(), HasSubstr("gps.csv: its fixes (1766650000.000 to "
                                          "1766650000.100 s) do not overlap the flight's frames "
                                          "(0.000 to 60.000 s on the GPS clock)"));
    }
  }
  // With the frames on the GPS clock (the caller adds evaluation.time_offset_s) it reads.
  EXPECT_EQ(ReadFlightGpsCsv(dir.File("gps.csv"), BadInputPolicy::kStrict, 1766650000.0,
                             1766650000.1, &warnings)
                .size(),
            2u);
}

TEST(GpsLogTest, MissingFile) {
  try {
    ReadGpsCsv("/no/such/gps.csv", BadInputPolicy::kSkip, nullptr);
    FAIL();
  } catch (const InputError& error) {
    EXPECT_STREQ(error.what(), "/no/such/gps.csv: cannot open (missing or unreadable)");
  }
}

}  // namespace
}  // namespace pavemap
