pavemap_add_library(NAME pavemap_core
  SRCS
    error.cc
    json_fields.cc
    progress.cc
    rigid3d.cc
    stereo_rig.cc
    timer.cc
  PUBLIC_LINK_LIBS Eigen3::Eigen glog::glog nlohmann_json::nlohmann_json Threads::Threads)
