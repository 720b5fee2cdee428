# Module mapping: dense depth fusion, filters, height above the road, damage, PLY export.
# Layer: mapping -> stereo, geo, io, core (never vo/ba/eval). See docs/mapping.md.
# PCL is found and included here only, so other modules do not pay its compile time.
find_package(PCL 1.10 REQUIRED COMPONENTS common kdtree search filters)

pavemap_add_library(NAME pavemap_mapping
  SRCS
    damage.cc
    depth_fusion.cc
    disparity_refinement.cc
    mapping_options.cc
    ply_map.cc
    surface_fit.cc
  PUBLIC_LINK_LIBS pavemap_stereo pavemap_core pavemap_io pavemap_geo opencv_core opencv_imgproc
  PRIVATE_LINK_LIBS ${PCL_LIBRARIES})
target_include_directories(pavemap_mapping SYSTEM PRIVATE ${PCL_INCLUDE_DIRS})
target_compile_definitions(pavemap_mapping PRIVATE ${PCL_DEFINITIONS})
