pavemap_add_test(NAME flight_reader_test
  SRCS flight_reader_test.cc flight_fixture.cc LINK_LIBS pavemap_io)
pavemap_add_test(NAME calibration_test
  SRCS calibration_test.cc flight_fixture.cc LINK_LIBS pavemap_io)
pavemap_add_test(NAME atomic_write_test SRCS atomic_write_test.cc LINK_LIBS pavemap_io)
pavemap_add_test(NAME csv_trajectory_test SRCS csv_trajectory_test.cc LINK_LIBS pavemap_io)
pavemap_add_test(NAME image_read_test SRCS image_read_test.cc LINK_LIBS pavemap_io)
