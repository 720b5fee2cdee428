pavemap_add_test(NAME pose_optimizer_test
  SRCS pose_optimizer_test.cc
  LINK_LIBS GTest::gtest_main pavemap_vo)
pavemap_add_test(NAME stereo_odometry_test
  SRCS stereo_odometry_test.cc ../features/textured_plane_world.cc
  LINK_LIBS GTest::gtest_main pavemap_vo opencv_imgproc nlohmann_json::nlohmann_json)
pavemap_add_test(NAME run_vo_test
  SRCS run_vo_test.cc ../features/textured_plane_world.cc
  LINK_LIBS GTest::gtest_main pavemap_vo opencv_imgproc opencv_imgcodecs nlohmann_json::nlohmann_json)
pavemap_add_test(NAME frame_record_store_test
  SRCS frame_record_store_test.cc
  LINK_LIBS GTest::gtest_main pavemap_vo)
pavemap_add_test(NAME spill_file_test
  SRCS spill_file_test.cc
  LINK_LIBS GTest::gtest_main pavemap_vo)
