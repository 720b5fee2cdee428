# Module stereo: dense disparity, depth, normal maps and the per-frame ground plane.
# Layer: stereo -> io, core (never vo/ba). See docs/stereo.md.
pavemap_add_library(NAME pavemap_stereo
  SRCS
    disparity_run.cc
    ground_plane.cc
    spline_rows.cc
    motion_stereo.cc
    stereo_io.cc
    stereo_matcher.cc
    stereo_options.cc
  PUBLIC_LINK_LIBS pavemap_io pavemap_core opencv_core opencv_imgproc opencv_calib3d
  PRIVATE_LINK_LIBS opencv_ximgproc opencv_imgcodecs)
