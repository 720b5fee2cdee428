# Speed of `pavemap evaluate` on a flight of the paper's size (26 000 frames at 30 Hz against
# 10 Hz GPS); figures in results/eval.md (benchmarks/eval/run_eval_results.sh).
pavemap_add_benchmark(NAME eval_bench SRCS eval_bench.cc LINK_LIBS pavemap_eval)
target_include_directories(eval_bench PRIVATE ${PROJECT_SOURCE_DIR}/tests)
