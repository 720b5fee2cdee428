# Module features: FAST/ORB detection with grid bucketing, stereo matching (see docs/vo.md).
pavemap_add_library(NAME pavemap_features
  SRCS
    orb_extractor.cc
    stereo_matcher.cc
  PUBLIC_LINK_LIBS pavemap_core opencv_core opencv_imgproc opencv_features2d
  PRIVATE_LINK_LIBS pavemap_stereo nlohmann_json::nlohmann_json)
