#include "pipelines/pipeline_config.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "core/error.h"
#include "io/json_file.h"
#include "support/test_support.h"

namespace pavemap {
namespace {

using ::testing::HasSubstr;
using testing::TempDir;
using testing::WriteTextFile;

template <typename F>
std::string ErrorOf(F&& f) {
  try {
    f();
  } catch (const InputError& error) {
    return error.what();
  }
  return "(no error)";
}

// Tests run from the project root.
TEST(PipelineConfigTest, DefaultJsonIsExactlyTheDefaults) {
  const std::string file = testing::ReadTextFile("configs/default.json");
  ASSERT_FALSE(file.empty()) << "configs/default.json is missing";
  EXPECT_EQ(nlohmann::json::parse(file), nlohmann::json::parse(PipelineConfigToText(PipelineConfig{})))
      << "configs/default.json differs from the options' in-class defaults. Regenerate it with\n"
         "  build/pipelines/pavemap config --dump-defaults -o configs/default.json\n"
         "(or scripts/update_default_config.sh) and commit it with the option change.";
  EXPECT_EQ(file, PipelineConfigToText(PipelineConfig{}))
      << "configs/default.json has the right values but not the generated layout; regenerate it "
         "with scripts/update_default_config.sh";
}

TEST(PipelineConfigTest, DefaultJsonLoadsAsTheDefaults) {
  const PipelineConfig config = LoadPipelineConfig("configs/default.json", {});
  EXPECT_EQ(PipelineConfigToText(config), PipelineConfigToText(PipelineConfig{}));
}

TEST(PipelineConfigTest, EverySectionRoundTripsThroughJson) {
  const nlohmann::ordered_json defaults = PipelineConfigToJson(PipelineConfig{});
  const PipelineConfig read =
      PipelineConfigFromJson(nlohmann::json::parse(defaults.dump()), "round trip");
  EXPECT_EQ(PipelineConfigToJson(read), defaults);
}

TEST(PipelineConfigTest, ConfigFileOverridesDefaultsAndSetOverridesTheFile) {
  TempDir dir;
  WriteTextFile(dir.File("c.json"),
                R"({"input": {"layout": "kitti", "bad_frame_policy": "strict"}})");
  PipelineConfig config = LoadPipelineConfig(dir.File("c.json"), {});
  EXPECT_EQ(config.input.layout, FlightLayout::kKitti);
  EXPECT_EQ(config.input.bad_frame_policy, BadInputPolicy::kStrict);
  EXPECT_TRUE(config.input.keep_color);  // untouched keys keep their defaults
  config = LoadPipelineConfig(dir.File("c.json"),
                              {"input.layout=euroc", "input.keep_color=false"});
  EXPECT_EQ(config.input.layout, FlightLayout::kEuroc);
  EXPECT_EQ(config.input.bad_frame_policy, BadInputPolicy::kStrict);
  EXPECT_FALSE(config.input.keep_color);
  // A later --set wins over an earlier one.
  config = LoadPipelineConfig("", {"input.layout=kitti", "input.layout=\"pavemap\""});
  EXPECT_EQ(config.input.layout, FlightLayout::kPavemap);
}

TEST(PipelineConfigTest, UnknownKeysAreErrorsThatNameThem) {
  TempDir dir;
  WriteTextFile(dir.File("c.json"), R"({"input": {"layout": "auto", "colour": true}})");
  EXPECT_EQ(ErrorOf([&] { LoadPipelineConfig(dir.File("c.json"), {}); }),
            dir.File("c.json") + ": section 'input': unknown key 'colour'");
  WriteTextFile(dir.File("c.json"), R"({"inputs": {}})");
  EXPECT_EQ(ErrorOf([&] { LoadPipelineConfig(dir.File("c.json"), {}); }),
            dir.File("c.json") + ": unknown key 'inputs'");
  EXPECT_EQ(ErrorOf([] { LoadPipelineConfig("", {"input.nope=1"}); }),
            "--set input.nope=1: section 'input': unknown key 'nope'");
  EXPECT_EQ(ErrorOf([] { LoadPipelineConfig("", {"nosection.key=1"}); }),
            "--set nosection.key=1: unknown key 'nosection'");
}

TEST(PipelineConfigTest, BadValuesAndSyntax) {
  TempDir dir;
  WriteTextFile(dir.File("c.json"), R"({"input": {"keep_color": "yes"}})");
  EXPECT_EQ(ErrorOf([&] { LoadPipelineConfig(dir.File("c.json"), {}); }),
            dir.File("c.json") + ": section 'input': field 'keep_color': expected true or false");
  WriteTextFile(dir.File("c.json"), R"({"input": {"layout": "kitti",}})");
  EXPECT_THAT(ErrorOf([&] { LoadPipelineConfig(dir.File("c.json"), {}); }),
              HasSubstr(dir.File("c.json") + ": malformed JSON"));
  EXPECT_THAT(ErrorOf([] { LoadPipelineConfig("", {"input.bad_frame_policy=lenient"}); }),
              HasSubstr("field 'bad_frame_policy': unknown bad-input policy 'lenient' (expected "
                        "'strict' or 'skip')"));
  EXPECT_EQ(ErrorOf([] { LoadPipelineConfig("", {"layout=kitti"}); }),
            "--set 'layout=kitti': expected section.key=value");
  EXPECT_EQ(ErrorOf([] { LoadPipelineConfig("", {"input.layout"}); }),
            "--set 'input.layout': expected section.key=value");
  EXPECT_THAT(ErrorOf([] { LoadPipelineConfig("/no/such.json", {}); }),
              HasSubstr("/no/such.json: cannot open"));
}

TEST(PipelineConfigTest, DescribeListsEveryKeyWithItsDefault) {
  const std::string text = DescribePipelineConfig();
  EXPECT_THAT(text, HasSubstr("  input.layout = \"auto\"\n"));
  EXPECT_THAT(text, HasSubstr("  input.bad_frame_policy = \"skip\"\n"));
  EXPECT_THAT(text, HasSubstr("  input.keep_color = true\n"));
  // One line per leaf of the JSON.
  int leaves = 0;
  std::function<void(const nlohmann::ordered_json&)> count = [&](const nlohmann::ordered_json& j) {
    for (const auto& item : j) {
      if (item.is_object()) {
        count(item);
      } else {
        ++leaves;
      }
    }
  };
  count(PipelineConfigToJson(PipelineConfig{}));
  EXPECT_EQ(static_cast<int>(std::count(text.begin(), text.end(), '\n')), leaves);
}

}  // namespace
}  // namespace pavemap
