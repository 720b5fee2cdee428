# Module vo: stereo visual odometry with the ground-normal factor (see docs/vo.md).
# Layering: vo → features, ba, io, core (never stereo).
pavemap_add_library(NAME pavemap_vo
  SRCS
    pose_optimizer.cc
    run_vo.cc
    spill_file.cc
    stereo_odometry.cc
    vo_options.cc
  PUBLIC_LINK_LIBS pavemap_features pavemap_ba pavemap_io pavemap_core opencv_core
  PRIVATE_LINK_LIBS opencv_calib3d opencv_video Ceres::ceres nlohmann_json::nlohmann_json)
