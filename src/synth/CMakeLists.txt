# Module synth: the synthetic stereo flight renderer (docs/synth.md).
pavemap_add_library(NAME pavemap_synth
  SRCS
    gps_simulator.cc
    road_scene.cc
    stereo_renderer.cc
    synth.cc
    uav_trajectory.cc
  PUBLIC_LINK_LIBS pavemap_core pavemap_io pavemap_geo opencv_core opencv_imgproc
    opencv_imgcodecs)
