pavemap_add_test(NAME statistics_test SRCS statistics_test.cc
  LINK_LIBS pavemap_eval GTest::gtest_main)
pavemap_add_test(NAME alignment_test SRCS alignment_test.cc
  LINK_LIBS pavemap_eval GTest::gtest_main)
pavemap_add_test(NAME association_test SRCS association_test.cc
  LINK_LIBS pavemap_eval GTest::gtest_main)
pavemap_add_test(NAME trajectory_metrics_test SRCS trajectory_metrics_test.cc
  LINK_LIBS pavemap_eval GTest::gtest_main)
pavemap_add_test(NAME tables_test SRCS tables_test.cc
  LINK_LIBS pavemap_eval GTest::gtest_main)
pavemap_add_test(NAME evaluate_test SRCS evaluate_test.cc
  LINK_LIBS pavemap_eval GTest::gtest_main)
# Skips when ../shared/data/trajectories/kitti00 is absent.
pavemap_add_test(NAME kitti_evo_test SRCS kitti_evo_test.cc
  LINK_LIBS pavemap_eval GTest::gtest_main)
# Runs the pavemap binary.
pavemap_add_test(NAME evaluate_cli_test SRCS evaluate_cli_test.cc
  LINK_LIBS pavemap_eval GTest::gtest_main USES_CLI)
