pavemap_add_test(NAME cost_functions_test SRCS cost_functions_test.cc LINK_LIBS pavemap_ba GTest::gtest_main)
pavemap_add_test(NAME sparse_map_io_test SRCS sparse_map_io_test.cc LINK_LIBS pavemap_ba GTest::gtest_main)
pavemap_add_test(NAME bundle_adjuster_test SRCS bundle_adjuster_test.cc LINK_LIBS pavemap_ba GTest::gtest_main)
pavemap_add_test(NAME run_ba_test SRCS run_ba_test.cc LINK_LIBS pavemap_ba GTest::gtest_main)
