pavemap_add_test(NAME stage_cache_test SRCS stage_cache_test.cc LINK_LIBS pavemap_pipelines GTest::gtest_main)
pavemap_add_test(NAME batch_test SRCS batch_test.cc LINK_LIBS pavemap_pipelines GTest::gtest_main)
