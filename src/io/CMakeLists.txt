pavemap_add_library(NAME pavemap_io
  SRCS
    atomic_write.cc
    calibration.cc
    csv.cc
    flight_reader.cc
    json_file.cc
    trajectory_io.cc
  PUBLIC_LINK_LIBS pavemap_core opencv_core opencv_imgproc opencv_imgcodecs opencv_calib3d)
# libdeflate (a dependency of libtiff, so normally present) decodes the flights' PNGs about
# twice as fast as zlib; without it every image goes through cv::imread.
find_path(PAVEMAP_LIBDEFLATE_INCLUDE libdeflate.h)
find_library(PAVEMAP_LIBDEFLATE_LIBRARY deflate)
if(PAVEMAP_LIBDEFLATE_INCLUDE AND PAVEMAP_LIBDEFLATE_LIBRARY)
  target_compile_definitions(pavemap_io PRIVATE PAVEMAP_HAVE_LIBDEFLATE)
  target_include_directories(pavemap_io PRIVATE ${PAVEMAP_LIBDEFLATE_INCLUDE})
  target_link_libraries(pavemap_io PRIVATE ${PAVEMAP_LIBDEFLATE_LIBRARY})
endif()
