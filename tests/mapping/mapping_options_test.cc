#include "mapping/mapping_options.h"

#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "core/error.h"

namespace pavemap {
namespace {

TEST(MappingOptionsTest, JsonRoundTripKeepsEveryValue) {
  MappingOptions options;
  options.fusion.voxel_size_m = 0.01;
  options.fusion.min_views = 3;
  options.outliers.mean_k = 8;
  options.surface.order = 2;
  options.damage.min_area_m2 = 0.02;
  const nlohmann::json j = MappingOptionsToJson(options);
  MappingOptions read;
  MappingOptionsFromJson(j, "test", &read);
  EXPECT_EQ(nlohmann::json(MappingOptionsToJson(read)), j);
  EXPECT_EQ(read.fusion.voxel_size_m, 0.01);
  EXPECT_EQ(read.surface.order, 2);
}

TEST(MappingOptionsTest, UnknownKeysAreErrorsThatNameThem) {
  MappingOptions options;
  const nlohmann::json j = {{"fusion", {{"voxel_size", 0.01}}}};
  try {
    MappingOptionsFromJson(j, "config.json: section 'mapping'", &options);
    FAIL();
  } catch (const InputError& error) {
    EXPECT_NE(std::string(error.what()).find("'voxel_size'"), std::string::npos) << error.what();
    EXPECT_NE(std::string(error.what()).find("mapping'.fusion"), std::string::npos) << error.what();
  }
  EXPECT_THROW(MappingOptionsFromJson({{"fusoin", nlohmann::json::object()}}, "x", &options), InputError);
  EXPECT_THROW(MappingOptionsFromJson({{"fusion", {{"min_views", 1.5}}}}, "x", &options), InputError);
}

TEST(MappingOptionsTest, CheckRejectsOutOfRangeValues) {
  MappingOptions options;
  EXPECT_NO_THROW(options.Check());
  options.damage.depth_threshold_m = 0.01;
  EXPECT_THROW(options.Check(), std::invalid_argument);
  options = MappingOptions{};
  options.surface.window_size_m = 20.0;  // wider than a tile
  EXPECT_THROW(options.Check(), std::invalid_argument);
  options = MappingOptions{};
  options.fusion.voxel_size_m = 0.0;
  EXPECT_THROW(options.Check(), std::invalid_argument);
  options = MappingOptions{};
  options.damage.noise_block_m = 0.0;
  EXPECT_THROW(options.Check(), std::invalid_argument);
  options = MappingOptions{};
  options.damage.min_mean_depth_sigmas = -1.0;
  EXPECT_THROW(options.Check(), std::invalid_argument);
}

}  // namespace
}  // namespace pavemap
