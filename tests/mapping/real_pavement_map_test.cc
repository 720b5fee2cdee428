// A real stereo pair of asphalt with a pothole (ZED camera at ~0.5-1 m, shared data): the
// single-pair map is exported, and the pothole is found as a damage candidate inside the
// region marked by hand from the image.

#include <gtest/gtest.h>

#include <filesystem>
#include <opencv2/imgcodecs.hpp>

#include "mapping/damage.h"
#include "mapping/depth_fusion.h"
#include "mapping/ply_map.h"
#include "stereo/stereo_matcher.h"
#include "support/test_support.h"

namespace pavemap {
namespace {

// README: rectified at this scale, f ~ 695 px, b ~ 0.1194 m.
StereoRig PavementRig(const cv::Mat& image) {
  StereoRig rig;
  rig.width = image.cols;
  rig.height = image.rows;
  rig.fx = rig.fy = 695.0;
  rig.cx = 0.5 * (image.cols - 1);
  rig.cy = 0.5 * (image.rows - 1);
  rig.baseline_m = 0.1194;
  return rig;
}

// A single close-range pair: one view, mm pixels, a ~1 m x 0.7 m footprint.
MappingOptions SinglePairOptions() {
  MappingOptions options;
  options.fusion.voxel_size_m = 0.005;
  options.fusion.min_views = 1;
  options.fusion.tile_size_m = 2.0;
  options.surface.cell_size_m = 0.05;
  options.surface.window_size_m = 0.5;
  options.surface.smoothing_radius_m = 0.01;
  options.damage.cell_size_m = 0.005;
  // The pothole's dark interior has little valid stereo; what is mapped below -1.5 cm is
  // its wall band, ~5-10 cm^2 at mm resolution.
  options.damage.min_area_m2 = 0.0005;
  options.damage.min_observations = 1;
  options.damage.max_depth_radius_m = 0.01;
  // The pothole runs out of the image at its lower edge (rows 400-520 of 520), so it cannot
  // be enclosed by mapped road: enclosure off. Noise blocks of 10 cm for the ~0.9 m x 0.45 m
  // footprint (the defaults are for flights).
  options.damage.border_margin_m = 0.0;
  options.damage.noise_block_m = 0.1;
  return options;
}

TEST(RealPavementMapTest, SinglePairCloudIsExportedAndItsPotholeFound) {
  PAVEMAP_SKIP_WITHOUT_SHARED_DATA("stereo_pairs/real_pavement/model1");
  const std::string dir = testing::SharedDataDir() + "/stereo_pairs/real_pavement/model1";
  const cv::Mat left = cv::imread(dir + "/L1.png", cv::IMREAD_COLOR);
  const cv::Mat right = cv::imread(dir + "/R1.png", cv::IMREAD_COLOR);
  ASSERT_FALSE(left.empty());
  ASSERT_FALSE(right.empty());
  const StereoRig rig = PavementRig(left);
  StereoOptions stereo_options;
  stereo_options.min_depth_m = 0.5;  // disparities 85-155 px
  stereo_options.max_depth_m = 1.1;
  const StereoMatcher matcher(rig, stereo_options);
  StereoOutputs outputs;
  outputs.depth = true;
  outputs.normals = true;
  const FrameStereo stereo = matcher.Compute(left, right, outputs);
  ASSERT_TRUE(stereo.ok) << stereo.failure;
  ASSERT_TRUE(stereo.plane.valid);

  // The map frame is the camera frame; up is the road plane's normal (toward the camera).
  const MappingOptions options = SinglePairOptions();
  const Eigen::Vector3d up = stereo.plane.normal_in_cam;
  CollectingSink collected;
  testing::TempDir out;
  PlyMapWriter ply(out.File("map.ply"), MapGeoreference{});
  DamageDetector damage(options.damage, GroundFromMap(up));
  DepthFusion fusion(options, rig, up, {&collected, &ply, &damage});
  FusionFrame frame;
  frame.depth_m = stereo.depth;
  frame.normal_in_cam = stereo.normals;
  frame.color = left;
  frame.confidence = stereo.confidence;
  fusion.Integrate(frame);
  fusion.Finish();
  ply.Commit();
  const std::vector<DamageCandidate> candidates = damage.Candidates();
  WriteDamageCsv(out.File("damage.csv"), candidates, nullptr);

  // A dense cloud: the footprint is ~0.9 m x 0.45 m at 5 mm cells.
  EXPECT_GT(collected.points().size(), 8000u);
  EXPECT_EQ(ReadPlyMap(out.File("map.ply"), nullptr).size(), collected.points().size());
  // Intact asphalt sits on the fitted surface (mm-level aggregate texture).
  double sum_sq = 0.0;
  for (const MapPoint& p : collected.points()) sum_sq += p.height_m * p.height_m;
  EXPECT_LT(std::sqrt(sum_sq / collected.points().size()), 0.006);

  // Hand-marked from L1.png: the pothole's dark hole, bottom centre of the image.
  const cv::Rect pothole_in_image(505, 400, 130, 110);
  int inside = 0;
  double deepest = 0.0;
  for (const DamageCandidate& c : candidates) {
    const Eigen::Vector3d uvw = c.centre_in_map;
    const cv::Point pixel(static_cast<int>(rig.fx * uvw.x() / uvw.z() + rig.cx),
                          static_cast<int>(rig.fy * uvw.y() / uvw.z() + rig.cy));
    if (pothole_in_image.contains(pixel)) {
      ++inside;
      deepest = std::max(deepest, c.max_depth_m);
      // Close range: the local noise of the map is mm-level, the pothole far above it.
      EXPECT_LT(c.noise_sigma_m, 0.004);
      EXPECT_GT(c.significance, 5.0);
    }
  }
  EXPECT_GE(inside, 1) << candidates.size() << " candidates, none in the marked pothole";
  EXPECT_GT(deepest, 0.02);  // a real pothole, several cm deep
  // Few candidates elsewhere on a 0.4 m^2 patch of intact road.
  EXPECT_LE(static_cast<int>(candidates.size()) - inside, 2);
}

}  // namespace
}  // namespace pavemap
