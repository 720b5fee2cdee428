pavemap_add_benchmark(NAME vo_bench
  SRCS vo_bench.cc ${PROJECT_SOURCE_DIR}/tests/features/textured_plane_world.cc
  LINK_LIBS pavemap_vo opencv_imgproc)
target_include_directories(vo_bench PRIVATE ${PROJECT_SOURCE_DIR}/tests)
