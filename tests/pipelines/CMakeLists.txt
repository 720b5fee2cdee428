pavemap_add_test(NAME stage_cache_test SRCS stage_cache_test.cc LINK_LIBS pavemap_pipelines GTest::gtest_main)
pavemap_add_test(NAME batch_test SRCS batch_test.cc pipeline_test_util.cc
  LINK_LIBS pavemap_pipelines GTest::gtest_main LABELS slow)
pavemap_add_test(NAME pipeline_config_test SRCS pipeline_config_test.cc LINK_LIBS pavemap_pipelines GTest::gtest_main)
pavemap_add_test(NAME cli_test SRCS cli_test.cc ../io/flight_fixture.cc
  LINK_LIBS pavemap_io opencv_imgproc opencv_calib3d)
pavemap_add_test(NAME reconstruct_test SRCS reconstruct_test.cc pipeline_test_util.cc
  LINK_LIBS pavemap_pipelines GTest::gtest_main LABELS slow)
pavemap_add_test(NAME e2e_test SRCS e2e_test.cc pipeline_test_util.cc
  LINK_LIBS pavemap_pipelines GTest::gtest_main LABELS slow)
pavemap_add_test(NAME slurm_test SRCS slurm_test.cc pipeline_test_util.cc
  LINK_LIBS pavemap_pipelines GTest::gtest_main LABELS slurm slow TIMEOUT 900)
