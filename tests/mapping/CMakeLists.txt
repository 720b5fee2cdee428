pavemap_add_test(NAME surface_fit_test SRCS surface_fit_test.cc LINK_LIBS pavemap_mapping GTest::gtest_main)
pavemap_add_test(NAME depth_fusion_test SRCS depth_fusion_test.cc LINK_LIBS pavemap_mapping GTest::gtest_main)
pavemap_add_test(NAME ply_map_test SRCS ply_map_test.cc LINK_LIBS pavemap_mapping GTest::gtest_main)
pavemap_add_test(NAME damage_test SRCS damage_test.cc LINK_LIBS pavemap_mapping GTest::gtest_main)
pavemap_add_test(NAME mapping_options_test SRCS mapping_options_test.cc LINK_LIBS pavemap_mapping GTest::gtest_main)
pavemap_add_test(NAME normal_map_test SRCS normal_map_test.cc LINK_LIBS pavemap_stereo GTest::gtest_main)
pavemap_add_test(NAME disparity_refinement_test SRCS disparity_refinement_test.cc LINK_LIBS pavemap_mapping GTest::gtest_main)
pavemap_add_test(NAME fuse_stage_test SRCS fuse_stage_test.cc ../pipelines/pipeline_test_util.cc
  LINK_LIBS pavemap_pipelines GTest::gtest_main LABELS slow)
pavemap_add_test(NAME real_pavement_map_test SRCS real_pavement_map_test.cc LINK_LIBS pavemap_mapping pavemap_stereo opencv_imgcodecs GTest::gtest_main)
# The PLY test loads map.ply with PCL's own reader. find_package(PCL COMPONENTS io) drags in
# VTK, whose Debian CMake config is broken without MPI, so pcl_io is linked by name (its
# PLY reader needs no VTK headers).
find_package(PCL 1.10 REQUIRED COMPONENTS common)
find_library(PAVEMAP_PCL_IO_LIBRARY NAMES pcl_io REQUIRED)
target_include_directories(mapping_ply_map_test SYSTEM PRIVATE ${PCL_INCLUDE_DIRS})
target_link_libraries(mapping_ply_map_test PRIVATE ${PAVEMAP_PCL_IO_LIBRARY} ${PCL_LIBRARIES})
# The grid-based statistical outlier filter is checked against PCL's own.
find_package(PCL 1.10 REQUIRED COMPONENTS common kdtree search filters)
pavemap_add_test(NAME outlier_filter_test SRCS outlier_filter_test.cc LINK_LIBS pavemap_mapping GTest::gtest_main)
target_include_directories(mapping_outlier_filter_test SYSTEM PRIVATE ${PCL_INCLUDE_DIRS})
target_compile_definitions(mapping_outlier_filter_test PRIVATE ${PCL_DEFINITIONS})
target_link_libraries(mapping_outlier_filter_test PRIVATE ${PCL_LIBRARIES})
