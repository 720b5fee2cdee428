// The pavemap binary as a user meets it: help, version, config handling, and the exit code
// and one-line message of every bad-input case (through `pavemap check`, which opens and
// reads a flight exactly as the stages do, and through `pavemap reconstruct` for the
// headline cases).

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <functional>
#include <regex>
#include <sstream>

#include "io/flight_fixture.h"
#include "support/test_support.h"

namespace pavemap {
namespace {
namespace fs = std::filesystem;

using ::testing::HasSubstr;
using ::testing::Not;
using testing::TempDir;
using testing::WriteTextFile;

constexpr int kInputErrorExit = 1;

struct Result {
  int exit_code;
  std::string output;  // stdout + stderr
};

Result RunPavemap(const std::string& arguments) {
  Result result;
  result.exit_code = testing::RunCommand("'" + testing::PavemapBinary() + "' " + arguments,
                                         &result.output);
  return result;
}

std::string LastLine(const std::string& text) {
  std::string trimmed = text;
  while (!trimmed.empty() && trimmed.back() == '\n') trimmed.pop_back();
  return trimmed.substr(trimmed.rfind('\n') == std::string::npos ? 0 : trimmed.rfind('\n') + 1);
}

int CountLines(const std::string& text) {
  return static_cast<int>(std::count(text.begin(), text.end(), '\n'));
}

class CliTest : public ::testing::Test {
 protected:
  void SetUp() override {
    ASSERT_TRUE(fs::exists(testing::PavemapBinary()))
        << "PAVEMAP_BINARY=" << testing::PavemapBinary() << " does not exist (run through ctest)";
  }
};

TEST_F(CliTest, HelpListsTheSubcommands) {
  const Result result = RunPavemap("--help");
  EXPECT_EQ(result.exit_code, 0);
  for (const char* command : {"reconstruct", "config", "check"}) {
    EXPECT_THAT(result.output, HasSubstr("\n  " + std::string(command) + " ")) << command;
  }
  EXPECT_EQ(RunPavemap("").exit_code != 0, true) << "a subcommand is required";
}

TEST_F(CliTest, EverySubcommandHasHelp) {
  const std::string help = RunPavemap("--help").output;
  const size_t start = help.find("Subcommands:");
  ASSERT_NE(start, std::string::npos);
  std::istringstream lines(help.substr(start));
  std::string line;
  int commands = 0;
  while (std::getline(lines, line)) {
    std::smatch match;
    if (!std::regex_match(line, match, std::regex("^  ([a-z][a-z0-9-]*)  .*"))) continue;
    const Result result = RunPavemap(match[1].str() + " --help");
    EXPECT_EQ(result.exit_code, 0) << match[1] << ":\n" << result.output;
    EXPECT_THAT(result.output, HasSubstr("Usage:")) << match[1];
    ++commands;
  }
  EXPECT_GE(commands, 3);
}

TEST_F(CliTest, CommandHelpListsEveryOptionWithItsDefault) {
  for (const char* command : {"reconstruct", "check", "config"}) {
    const Result result = RunPavemap(std::string(command) + " --help");
    ASSERT_EQ(result.exit_code, 0) << command;
    EXPECT_THAT(result.output, HasSubstr("--config")) << command;
    EXPECT_THAT(result.output, HasSubstr("--set SECTION.KEY=VALUE")) << command;
    EXPECT_THAT(result.output, HasSubstr("--layout LAYOUT:{auto,pavemap,kitti,euroc}=auto"))
        << command;
    // The config keys, each with its default.
    EXPECT_THAT(result.output, HasSubstr("  input.layout = \"auto\"\n")) << command;
    EXPECT_THAT(result.output, HasSubstr("  input.bad_frame_policy = \"skip\"\n")) << command;
    EXPECT_THAT(result.output, HasSubstr("  input.bad_gps_row_policy = \"skip\"\n")) << command;
    EXPECT_THAT(result.output, HasSubstr("  input.keep_color = true\n")) << command;
  }
}

TEST_F(CliTest, VersionPrintsVersionAndGitRevision) {
  const Result result = RunPavemap("--version");
  EXPECT_EQ(result.exit_code, 0);
  EXPECT_TRUE(std::regex_match(
      result.output,
      std::regex("pavemap [0-9]+\\.[0-9]+\\.[0-9]+ \\(git ([0-9a-f]{7,}(-dirty)?|unknown)\\)\n")))
      << result.output;
}

TEST_F(CliTest, ReconstructOfAMissingDirectoryIsOneLineNamingThePath) {
  TempDir out;
  const Result result = RunPavemap("reconstruct /no/such/dir -o '" + out.File("o") + "'");
  EXPECT_EQ(result.exit_code, kInputErrorExit);
  EXPECT_EQ(CountLines(result.output), 1) << result.output;
  EXPECT_THAT(result.output, HasSubstr("/no/such/dir"));
  EXPECT_EQ(result.output, "pavemap: error: /no/such/dir: no such flight directory\n");
}

TEST_F(CliTest, ReconstructOfAMissingDirectoryWithoutOutputNamesThePath) {
  const Result result = RunPavemap("reconstruct /no/such/dir");
  EXPECT_EQ(result.exit_code, kInputErrorExit);
  EXPECT_EQ(result.output, "pavemap: error: /no/such/dir: no such flight directory\n");
}

TEST_F(CliTest, ReconstructOfABadCalibrationNamesTheFileAndField) {
  TempDir dir;
  testing::WritePavemapFlight(dir.File("f"), {});
  WriteTextFile(dir.File("f/calibration.json"),
                R"({"camera_model": "pinhole", "image_width": 64, "image_height": 48,
                    "fx": 40, "fy": 40, "cx": 31.5, "cy": 23.5, "baseline_m": 0})");
  const Result result = RunPavemap("reconstruct '" + dir.File("f") + "' -o '" + dir.File("o") + "'");
  EXPECT_EQ(result.exit_code, kInputErrorExit);
  EXPECT_EQ(CountLines(result.output), 1) << result.output;
  EXPECT_THAT(result.output,
              HasSubstr(dir.File("f/calibration.json") +
                        ": field 'baseline_m': expected a positive number"));
}

TEST_F(CliTest, UnknownOptionIsAnErrorNamingIt) {
  const Result result = RunPavemap("check --frobnicate /tmp");
  EXPECT_NE(result.exit_code, 0);
  EXPECT_NE(result.exit_code, kInputErrorExit);  // a command-line error, not bad input
  EXPECT_THAT(result.output, HasSubstr("--frobnicate"));
  EXPECT_EQ(CountLines(result.output), 1) << result.output;
  EXPECT_THAT(result.output, HasSubstr("pavemap: error: "));
  const Result bad_layout = RunPavemap("check /tmp --layout colmap");
  EXPECT_NE(bad_layout.exit_code, 0);
  EXPECT_THAT(bad_layout.output, HasSubstr("colmap"));
}

TEST_F(CliTest, ConfigDumpDefaultsIsConfigsDefaultJson) {
  const Result result = RunPavemap("config --dump-defaults");
  EXPECT_EQ(result.exit_code, 0);
  EXPECT_EQ(result.output, testing::ReadTextFile("configs/default.json"))
      << "regenerate with: scripts/update_default_config.sh";
  TempDir dir;
  EXPECT_EQ(RunPavemap("config --dump-defaults -o '" + dir.File("d.json") + "'").exit_code, 0);
  EXPECT_EQ(testing::ReadTextFile(dir.File("d.json")), result.output);
}

TEST_F(CliTest, ConfigFileAndSetAreApplied) {
  TempDir dir;
  WriteTextFile(dir.File("c.json"), R"({"input": {"layout": "kitti"}})");
  const Result result = RunPavemap("config --config '" + dir.File("c.json") +
                            "' --set input.keep_color=false --set input.bad_frame_policy=strict");
  ASSERT_EQ(result.exit_code, 0) << result.output;
  EXPECT_THAT(result.output, HasSubstr("\"layout\": \"kitti\""));
  EXPECT_THAT(result.output, HasSubstr("\"keep_color\": false"));
  EXPECT_THAT(result.output, HasSubstr("\"bad_frame_policy\": \"strict\""));
  // --layout is --set input.layout=..., applied last.
  EXPECT_THAT(RunPavemap("config --set input.layout=kitti --layout euroc").output,
              HasSubstr("\"layout\": \"euroc\""));
}

TEST_F(CliTest, ConfigErrorsNameTheKeyOrFile) {
  TempDir dir;
  Result result = RunPavemap("config --set input.nope=1");
  EXPECT_EQ(result.exit_code, kInputErrorExit);
  EXPECT_EQ(result.output, "pavemap: error: --set input.nope=1: section 'input': unknown key 'nope'\n");
  WriteTextFile(dir.File("c.json"), R"({"input": {"layuot": "kitti"}})");
  result = RunPavemap("config --config '" + dir.File("c.json") + "'");
  EXPECT_EQ(result.exit_code, kInputErrorExit);
  EXPECT_EQ(result.output, "pavemap: error: " + dir.File("c.json") +
                               ": section 'input': unknown key 'layuot'\n");
  WriteTextFile(dir.File("c.json"), "{\"input\": ");
  result = RunPavemap("config --config '" + dir.File("c.json") + "'");
  EXPECT_EQ(result.exit_code, kInputErrorExit);
  EXPECT_EQ(CountLines(result.output), 1);
  EXPECT_THAT(result.output, HasSubstr(dir.File("c.json") + ": malformed JSON"));
  result = RunPavemap("config --config /no/such/config.json");
  EXPECT_NE(result.exit_code, 0);
  EXPECT_THAT(result.output, HasSubstr("/no/such/config.json"));
}

TEST_F(CliTest, CheckOfAGoodFlight) {
  TempDir dir;
  testing::PavemapFlightSpec spec;
  spec.with_gps = true;
  testing::WritePavemapFlight(dir.path(), spec);
  const Result result = RunPavemap("check '" + dir.path() + "'");
  EXPECT_EQ(result.exit_code, 0) << result.output;
  EXPECT_THAT(result.output, HasSubstr("layout: pavemap\n"));
  EXPECT_THAT(result.output, HasSubstr("3 of 3 read cleanly"));
  EXPECT_THAT(result.output,
              HasSubstr("gps: 3 fixes, 0.000 s to 0.200 s, median interval 100.0 ms\n"));
  EXPECT_THAT(result.output, HasSubstr("warnings: 0"));
}

TEST_F(CliTest, CheckReadsKittiAndEurocLayouts) {
  TempDir dir;
  testing::WriteKittiFlight(dir.File("kitti"), {});
  Result result = RunPavemap("check '" + dir.File("kitti") + "'");
  EXPECT_EQ(result.exit_code, 0) << result.output;
  EXPECT_THAT(result.output, HasSubstr("layout: kitti\n"));
  EXPECT_THAT(result.output, HasSubstr("rig: 72x40 fx=50.0000 fy=52.0000 cx=35.5000 cy=19.5000 "
                                       "baseline=0.540000 m\n"));
  result = RunPavemap("check --layout kitti '" + dir.File("kitti") + "'");
  EXPECT_EQ(result.exit_code, 0) << result.output;
  result = RunPavemap("check --layout euroc '" + dir.File("kitti") + "'");
  EXPECT_EQ(result.exit_code, kInputErrorExit);
  EXPECT_THAT(result.output, HasSubstr("mav0/cam0/sensor.yaml: cannot open"));
  testing::WriteEurocFlight(dir.File("euroc"), testing::MakeRawStereoScene(), 2);
  result = RunPavemap("check '" + dir.File("euroc") + "'");
  EXPECT_EQ(result.exit_code, 0) << result.output;
  EXPECT_THAT(result.output, HasSubstr("layout: euroc\n"));
  EXPECT_THAT(result.output, HasSubstr("(rectified by the reader)"));
}

// A good flight, broken by `corrupt`, checked with `extra` arguments: exit code 1 and a last
// line that is the one error message.
void ExpectCheckFails(const std::function<void(const std::string&)>& corrupt,
                      const std::string& extra, const std::string& expected) {
  TempDir dir;
  testing::PavemapFlightSpec spec;
  spec.with_gps = true;
  testing::WritePavemapFlight(dir.path(), spec);
  corrupt(dir.path());
  const Result result = RunPavemap("check '" + dir.path() + "' " + extra);
  EXPECT_EQ(result.exit_code, kInputErrorExit) << result.output;
  const std::string last = LastLine(result.output);
  EXPECT_THAT(last, HasSubstr("pavemap: error: ")) << result.output;
  EXPECT_THAT(last, HasSubstr(expected)) << result.output;
}

const char kStrictFrames[] = "--set input.bad_frame_policy=strict";
const char kStrictGps[] = "--set input.bad_gps_row_policy=strict";

void WriteCalibration(const std::string& dir, const std::string& fields) {
  WriteTextFile(dir + "/calibration.json", "{\"camera_model\": \"pinhole\", " + fields + "}");
}

TEST_F(CliTest, CheckCalibrationErrors) {
  ExpectCheckFails([](const std::string& d) { fs::remove(d + "/calibration.json"); }, "",
                   "calibration.json: cannot open (missing or unreadable)");
  ExpectCheckFails([](const std::string& d) { WriteTextFile(d + "/calibration.json", "{"); }, "",
                   "calibration.json: malformed JSON");
  ExpectCheckFails(
      [](const std::string& d) {
        WriteCalibration(d, R"("image_width": 64, "image_height": 48, "fx": 40, "fy": 40,
                               "cx": 31.5, "cy": 23.5)");
      },
      "", "calibration.json: missing field 'baseline_m'");
  ExpectCheckFails(
      [](const std::string& d) {
        WriteCalibration(d, R"("image_width": 64, "image_height": 48, "fx": 40, "fy": 40,
                               "cx": 31.5, "cy": 23.5, "baseline_m": 0.05, "skew": 0)");
      },
      "", "calibration.json: unknown key 'skew'");
  ExpectCheckFails(
      [](const std::string& d) {
        WriteCalibration(d, R"("image_width": "64", "image_height": 48, "fx": 40, "fy": 40,
                               "cx": 31.5, "cy": 23.5, "baseline_m": 0.05)");
      },
      "", "calibration.json: field 'image_width': expected an integer");
  ExpectCheckFails(
      [](const std::string& d) {
        WriteCalibration(d, R"("image_width": 64, "image_height": 48, "fx": -40, "fy": 40,
                               "cx": 31.5, "cy": 23.5, "baseline_m": 0.05)");
      },
      "", "calibration.json: field 'fx': expected a positive number");
  ExpectCheckFails(
      [](const std::string& d) {
        WriteCalibration(d, R"("image_width": 64, "image_height": 48, "fx": 40, "fy": 40,
                               "cx": 31.5, "cy": 23.5, "baseline_m": 0)");
      },
      "", "calibration.json: field 'baseline_m': expected a positive number");
  ExpectCheckFails(
      [](const std::string& d) {
        WriteCalibration(d, R"("image_width": 65, "image_height": 48, "fx": 40, "fy": 40,
                               "cx": 31.5, "cy": 23.5, "baseline_m": 0.05)");
      },
      "", "left/000000.png is 64x48 but the calibration (");
}

TEST_F(CliTest, CheckFrameErrors) {
  ExpectCheckFails([](const std::string& d) { fs::remove(d + "/left/000001.png"); }, kStrictFrames,
                   "frames.csv:3: image ");
  ExpectCheckFails([](const std::string& d) { fs::remove(d + "/left/000001.png"); }, kStrictFrames,
                   "left/000001.png is missing (frame 1)");
  ExpectCheckFails(
      [](const std::string& d) { WriteTextFile(d + "/right/000002.png", "garbage"); },
      kStrictFrames, "frames.csv:4: image ");
  ExpectCheckFails(
      [](const std::string& d) { WriteTextFile(d + "/right/000002.png", "garbage"); },
      kStrictFrames, "right/000002.png is unreadable or truncated (frame 2)");
  ExpectCheckFails(
      [](const std::string& d) { testing::TruncateFileToHalf(d + "/left/000001.png"); },
      kStrictFrames, "left/000001.png is unreadable or truncated (frame 1)");
  ExpectCheckFails(
      [](const std::string& d) {
        testing::WriteImage(d + "/right/000000.png", testing::NoiseImage(64, 40, 1, 3));
      },
      "", "right/000000.png is 64x40 but the left image is 64x48");
  ExpectCheckFails(
      [](const std::string& d) {
        WriteTextFile(d + "/frames.csv",
                      "timestamp_s,left,right\n0.1,left/000000.png,right/000000.png\n"
                      "0.0,left/000001.png,right/000001.png\n");
      },
      "", "frames.csv:3: non-monotonic timestamp 0.000000");
  ExpectCheckFails(
      [](const std::string& d) {
        WriteTextFile(d + "/frames.csv",
                      "timestamp_s,left,right\n0.1,left/000000.png,right/000000.png\n"
                      "0.1,left/000001.png,right/000001.png\n");
      },
      "", "frames.csv:3: duplicate timestamp 0.100000");
  ExpectCheckFails(
      [](const std::string& d) { WriteTextFile(d + "/frames.csv", "timestamp_s,left,right\n"); },
      "", "frames.csv: empty sequence");
}

TEST_F(CliTest, CheckUnderSkipReportsDroppedFramesWithTheirLines) {
  TempDir dir;
  testing::WritePavemapFlight(dir.path(), {});
  testing::TruncateFileToHalf(dir.File("left/000001.png"));
  const Result result = RunPavemap("check '" + dir.path() + "'");
  EXPECT_EQ(result.exit_code, 0) << result.output;
  EXPECT_THAT(result.output, HasSubstr("2 of 3 read cleanly"));
  EXPECT_THAT(result.output, HasSubstr("warnings: 1\n  " + dir.File("frames.csv") + ":3: image "));
  EXPECT_THAT(result.output, HasSubstr("is unreadable or truncated (frame 1); frame skipped"));
}

void WriteGps(const std::string& dir, const std::string& rows) {
  WriteTextFile(dir + "/gps.csv", "timestamp_s,latitude_deg,longitude_deg,altitude_m\n" + rows);
}

TEST_F(CliTest, CheckGpsErrorsUnderStrict) {
  ExpectCheckFails([](const std::string& d) { WriteGps(d, "0.0,48.1,11.5,520\n0.1,abc,11.5,520\n"); },
                   kStrictGps,
                   "gps.csv:3: column 'latitude_deg': expected a finite number, got 'abc'");
  ExpectCheckFails([](const std::string& d) { WriteGps(d, "0.0,48.1,nan,520\n"); }, kStrictGps,
                   "gps.csv:2: column 'longitude_deg': expected a finite number, got 'nan'");
  ExpectCheckFails([](const std::string& d) { WriteGps(d, "0.0,90.5,11.5,520\n"); }, kStrictGps,
                   "gps.csv:2: latitude 90.500000 outside [-90, 90]");
  ExpectCheckFails([](const std::string& d) { WriteGps(d, "0.0,48.1,-180.5,520\n"); }, kStrictGps,
                   "gps.csv:2: longitude -180.500000 outside [-180, 180]");
  ExpectCheckFails(
      [](const std::string& d) { WriteGps(d, "0.0,48.1,11.5,520\n0.2,48.1,11.5,520\n0.1,48.1,11.5,520\n"); },
      kStrictGps, "gps.csv:4: timestamp 0.100000 not after the previous fix's 0.200000");
  ExpectCheckFails([](const std::string& d) { WriteTextFile(d + "/gps.csv", "time,lat\n0,1\n"); },
                   "", "gps.csv:1: missing column 'timestamp_s', 'latitude_deg'");
}

TEST_F(CliTest, CheckGpsUnderSkipDropsRowsWithWarnings) {
  TempDir dir;
  testing::WritePavemapFlight(dir.path(), {});
  WriteGps(dir.path(), "0.0,48.1,11.5,520\n0.1,95,11.5,520\n0.2,48.1,11.5,520\n");
  const Result result = RunPavemap("check --open-only '" + dir.path() + "'");
  EXPECT_EQ(result.exit_code, 0) << result.output;
  EXPECT_THAT(result.output, HasSubstr("gps: 2 fixes"));
  EXPECT_THAT(result.output, HasSubstr(dir.File("gps.csv") +
                                       ":3: latitude 95.000000 outside [-90, 90]; row skipped"));
  EXPECT_THAT(result.output, Not(HasSubstr("read cleanly")));  // --open-only decodes nothing
}

// The ground truth is read as the evaluation reads it: counted when good, an error naming
// the file and line when not (before anything is reconstructed).
TEST_F(CliTest, CheckReadsTheGroundTruth) {
  TempDir dir;
  testing::WritePavemapFlight(dir.path(), {});
  fs::create_directories(dir.File("groundtruth"));
  WriteTextFile(dir.File("groundtruth/poses.tum"),
                "0.0 0 0 3 0 0 0 1\n0.1 0.1 0 3 0 0 0 1\n0.2 0.2 0 3 0 0 0 1\n");
  Result result = RunPavemap("check --open-only '" + dir.path() + "'");
  EXPECT_EQ(result.exit_code, 0) << result.output;
  EXPECT_THAT(result.output, HasSubstr("groundtruth: 3 poses"));
  WriteTextFile(dir.File("groundtruth/poses.tum"), "0.0 0 0 3 0 0 0 1\n0.1 0.1 zero 3 0 0 0 1\n");
  result = RunPavemap("check --open-only '" + dir.path() + "'");
  EXPECT_EQ(result.exit_code, kInputErrorExit) << result.output;
  EXPECT_THAT(LastLine(result.output), HasSubstr("groundtruth/poses.tum:2:")) << result.output;
}

// `check` summarises the frame timing: the median interval and the gaps of two or more
// missing frames (a single dropped frame is not one), with the longest.
TEST_F(CliTest, CheckSummarisesMissingFrames) {
  TempDir dir;
  testing::PavemapFlightSpec spec;
  spec.num_frames = 40;  // 0.0 to 3.9 s, every 0.1 s
  testing::WritePavemapFlight(dir.path(), spec);
  std::istringstream lines(testing::ReadTextFile(dir.File("frames.csv")));
  std::string list, line;
  for (int number = 1; std::getline(lines, line); ++number) {
    const int frame = number - 2;  // frame i is on line i + 2
    if (frame == 10 || frame == 11 || frame == 20 || (frame >= 30 && frame <= 34)) continue;
    list += line + "\n";
  }
  WriteTextFile(dir.File("frames.csv"), list);
  const Result result = RunPavemap("check --open-only '" + dir.path() + "'");
  EXPECT_EQ(result.exit_code, 0) << result.output;
  // Frame 35 (after frames 30-34 went missing) is on line 29 of the shortened list.
  EXPECT_THAT(result.output,
              HasSubstr("frame timing: median interval 100.0 ms, 2 gaps of two or more missing "
                        "frames (the longest 0.600 s, before the frame on line 29)"));
}

// A GPS outage is no error under either policy, but `check` names it: the fix after the gap,
// its length, and the ends of the flight the log leaves without a fix.
TEST_F(CliTest, CheckReportsGpsGapsAndUncoveredEnds) {
  TempDir dir;
  testing::PavemapFlightSpec spec;
  spec.num_frames = 40;  // 0.0 to 3.9 s
  testing::WritePavemapFlight(dir.path(), spec);
  WriteGps(dir.path(), "0.0,48.1,11.5,520\n0.1,48.1,11.5,520\n0.2,48.1,11.5,520\n"
                       "1.9,48.1,11.5,520\n2.0,48.1,11.5,520\n2.1,48.1,11.5,520\n");
  for (const char* policy : {"skip", "strict"}) {
    const Result result = RunPavemap("check --open-only --set input.bad_gps_row_policy=" +
                                     std::string(policy) + " '" + dir.path() + "'");
    EXPECT_EQ(result.exit_code, 0) << result.output;
    EXPECT_THAT(result.output, HasSubstr("warnings: 2\n"));
    EXPECT_THAT(result.output, HasSubstr(dir.File("gps.csv") +
                                         ":5: GPS gap: no fix for 1.7 s after line 4 "
                                         "(0.200 s to 1.900 s"));
    EXPECT_THAT(result.output, HasSubstr(dir.File("gps.csv") +
                                         ":7: no GPS fix for the last 1.8 s of the flight"));
  }
  // The frames on the GPS clock come from evaluation.time_offset_s: 10 s later, no fix
  // overlaps them, which is an error (two clocks) before anything is reconstructed.
  const Result shifted = RunPavemap("check --open-only --set evaluation.time_offset_s=10 '" +
                                    dir.path() + "'");
  EXPECT_EQ(shifted.exit_code, kInputErrorExit) << shifted.output;
  EXPECT_THAT(LastLine(shifted.output),
              HasSubstr("gps.csv: its fixes (0.000 to 2.100 s) do not overlap the flight's "
                        "frames (10.000 to 13.900 s on the GPS clock)"));
}

}  // namespace
}  // namespace pavemap
