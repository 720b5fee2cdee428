# Full-BA time against the number of keyframes (results/ba_scaling.md, run_scaling.sh).
pavemap_add_benchmark(NAME ba_bench SRCS ba_bench.cc LINK_LIBS pavemap_ba)
target_include_directories(ba_bench PRIVATE ${PROJECT_SOURCE_DIR}/tests)
# One reprojection block's evaluation: analytic Jacobians against automatic differentiation.
pavemap_add_benchmark(NAME cost_bench SRCS cost_bench.cc LINK_LIBS pavemap_ba)
