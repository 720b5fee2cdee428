# Disparity error of SGBM and of the mapping refinement on a synthetic flight (results/mapping.md).
add_executable(mapping_refinement_eval refinement_eval.cc)
target_compile_options(mapping_refinement_eval PRIVATE -Wall -Wextra -Werror)
target_link_libraries(mapping_refinement_eval PRIVATE pavemap_mapping pavemap_stereo opencv_imgcodecs)
# The damage detector on a map.ply: all at once vs tile by tile (results/memory.md).
add_executable(mapping_damage_replay damage_replay.cc)
target_compile_options(mapping_damage_replay PRIVATE -Wall -Wextra -Werror)
target_link_libraries(mapping_damage_replay PRIVATE pavemap_mapping)
