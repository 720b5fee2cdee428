# Module ba: Ceres cost functions and manifolds shared with the VO, the sparse-map file, and the
# full normal-constrained bundle adjustment. Layering: ba → io → core (never vo/stereo/features).
pavemap_add_library(NAME pavemap_ba
  SRCS
    ba_options.cc
    bundle_adjuster.cc
    cost_functions.cc
    normal_consistency.cc
    normal_weight.cc
    pose_parameterization.cc
    schur_ordering.cc
    run_ba.cc
    sparse_map_io.cc
  PUBLIC_LINK_LIBS pavemap_core pavemap_io Ceres::ceres)
