pavemap_add_test(NAME gps_log_test SRCS gps_log_test.cc LINK_LIBS pavemap_geo)
pavemap_add_test(NAME enu_test SRCS enu_test.cc LINK_LIBS pavemap_geo)
