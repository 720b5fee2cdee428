pavemap_add_test(NAME ground_plane_test SRCS ground_plane_test.cc LINK_LIBS GTest::gtest_main pavemap_stereo)
pavemap_add_test(NAME stereo_matcher_test SRCS stereo_matcher_test.cc LINK_LIBS GTest::gtest_main pavemap_stereo)
pavemap_add_test(NAME stereo_io_test SRCS stereo_io_test.cc LINK_LIBS GTest::gtest_main pavemap_stereo)
pavemap_add_test(NAME disparity_run_test SRCS disparity_run_test.cc
  LINK_LIBS GTest::gtest_main pavemap_stereo opencv_imgcodecs)
pavemap_add_test(NAME real_pavement_test SRCS real_pavement_test.cc
  LINK_LIBS GTest::gtest_main pavemap_stereo opencv_imgcodecs)
pavemap_add_test(NAME motion_stereo_test SRCS motion_stereo_test.cc
  LINK_LIBS GTest::gtest_main pavemap_stereo pavemap_synth)
pavemap_add_test(NAME spline_rows_test SRCS spline_rows_test.cc LINK_LIBS GTest::gtest_main pavemap_stereo)
