pavemap_add_library(NAME pavemap_pipelines
  SRCS
    pipeline_config.cc
    batch.cc
    check_flight.cc
    fuse_stage.cc
    ground_measurer.cc
    rig_stereo.cc
    reconstruct.cc
    stage_cache.cc
  PUBLIC_LINK_LIBS pavemap_ba pavemap_io pavemap_geo pavemap_eval pavemap_synth pavemap_stereo pavemap_mapping pavemap_vo)

# The thin CLI layer: one file per subcommand.
add_executable(pavemap
  main.cc
  cli_common.cc
  command_check.cc
  command_config.cc
  command_batch.cc
  command_evaluate.cc
  command_ba.cc
  command_vo.cc
  command_disparity.cc
  command_reconstruct.cc
  command_synth.cc
  command_fuse.cc)
target_compile_options(pavemap PRIVATE -Wall -Wextra -Werror)
target_link_libraries(pavemap PRIVATE pavemap_pipelines CLI11::CLI11)
