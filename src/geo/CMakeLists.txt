pavemap_add_library(NAME pavemap_geo
  SRCS
    enu.cc
    gps_log.cc
  PUBLIC_LINK_LIBS pavemap_core pavemap_io
  PRIVATE_LINK_LIBS ${GeographicLib_LIBRARIES})
target_include_directories(pavemap_geo PRIVATE ${GeographicLib_INCLUDE_DIRS})
