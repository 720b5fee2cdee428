pavemap_add_test(NAME core_test SRCS core_test.cc LINK_LIBS pavemap_core)
pavemap_add_test(NAME progress_test SRCS progress_test.cc LINK_LIBS pavemap_core)
