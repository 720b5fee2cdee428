pavemap_add_library(NAME pavemap_io
  SRCS
    atomic_write.cc
    calibration.cc
    csv.cc
    flight_reader.cc
    json_file.cc
    trajectory_io.cc
  PUBLIC_LINK_LIBS pavemap_core opencv_core opencv_imgproc opencv_imgcodecs opencv_calib3d)
