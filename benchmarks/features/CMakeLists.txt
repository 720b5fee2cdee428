pavemap_add_benchmark(NAME features_bench
  SRCS features_bench.cc ${PROJECT_SOURCE_DIR}/tests/features/textured_plane_world.cc
  LINK_LIBS pavemap_features opencv_imgproc)
target_include_directories(features_bench PRIVATE ${PROJECT_SOURCE_DIR}/tests)

# Not a timing benchmark: the sub-pixel bias of the stereo matcher on a rendered flight
# (results/subpixel_bias.md).
add_executable(stereo_subpixel_eval stereo_subpixel_eval.cc)
target_compile_options(stereo_subpixel_eval PRIVATE -Wall -Wextra -Werror)
target_link_libraries(stereo_subpixel_eval PRIVATE pavemap_features pavemap_io opencv_imgcodecs)
