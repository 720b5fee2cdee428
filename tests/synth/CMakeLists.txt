pavemap_add_test(NAME synth_model_test SRCS synth_model_test.cc LINK_LIBS pavemap_synth)
pavemap_add_test(NAME synth_render_test SRCS synth_render_test.cc
  LINK_LIBS pavemap_synth opencv_features2d)
pavemap_add_test(NAME synth_flight_test SRCS synth_flight_test.cc LINK_LIBS pavemap_synth)
