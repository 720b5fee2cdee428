pavemap_add_benchmark(NAME synth_bench SRCS synth_bench.cc LINK_LIBS pavemap_synth)
