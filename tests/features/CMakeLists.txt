pavemap_add_test(NAME orb_extractor_test
  SRCS orb_extractor_test.cc textured_plane_world.cc
  LINK_LIBS GTest::gtest_main pavemap_features opencv_imgproc nlohmann_json::nlohmann_json)
pavemap_add_test(NAME stereo_matcher_test
  SRCS stereo_matcher_test.cc textured_plane_world.cc
  LINK_LIBS GTest::gtest_main pavemap_features opencv_imgproc nlohmann_json::nlohmann_json)
