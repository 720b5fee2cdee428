# Speed of the stereo stage per 824x449 frame (Google Benchmark), and the accuracy evaluation
# behind results/stereo.md (scripts/benchmark_stereo.sh runs both).
pavemap_add_benchmark(NAME stereo_benchmark SRCS stereo_benchmark.cc LINK_LIBS pavemap_stereo)
target_include_directories(stereo_benchmark PRIVATE ${PROJECT_SOURCE_DIR}/tests)
add_executable(stereo_eval stereo_eval.cc)
target_compile_options(stereo_eval PRIVATE -Wall -Wextra -Werror)
target_include_directories(stereo_eval PRIVATE ${PROJECT_SOURCE_DIR}/tests)
target_link_libraries(stereo_eval PRIVATE pavemap_stereo opencv_imgcodecs nlohmann_json::nlohmann_json)
