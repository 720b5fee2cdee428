pavemap_add_benchmark(NAME features_bench
  SRCS features_bench.cc ${PROJECT_SOURCE_DIR}/tests/features/textured_plane_world.cc
  LINK_LIBS pavemap_features opencv_imgproc)
target_include_directories(features_bench PRIVATE ${PROJECT_SOURCE_DIR}/tests)
