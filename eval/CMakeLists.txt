# Evaluation: scores any trajectory file against GPS or ground truth. Depends only on io, geo
# and core (never on vo/ba/stereo), so it scores other tools' output too.
pavemap_add_library(NAME pavemap_eval
  SRCS
    alignment.cc
    association.cc
    eval_options.cc
    evaluate.cc
    reference.cc
    statistics.cc
    tables.cc
    trajectory_metrics.cc
  PUBLIC_LINK_LIBS pavemap_core pavemap_io pavemap_geo)
# Where scripts/plot_evaluation.py lives (PAVEMAP_SCRIPTS_DIR in the environment overrides).
target_compile_definitions(pavemap_eval PRIVATE
  PAVEMAP_SCRIPTS_DIR="${PROJECT_SOURCE_DIR}/scripts")
