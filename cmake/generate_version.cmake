# Run at build time (cmake -P) so that `pavemap --version` names the revision that was
# actually built, not the one present when cmake was configured.
#   -DSOURCE_DIR=... -DOUTPUT=... -DVERSION=...
execute_process(COMMAND git describe --always --dirty --abbrev=12 --match=NeVeRmAtCh
  WORKING_DIRECTORY ${SOURCE_DIR}
  OUTPUT_VARIABLE PAVEMAP_GIT_REVISION OUTPUT_STRIP_TRAILING_WHITESPACE
  ERROR_QUIET RESULT_VARIABLE git_result)
if(NOT git_result EQUAL 0 OR NOT PAVEMAP_GIT_REVISION)
  set(PAVEMAP_GIT_REVISION "unknown")
endif()
set(PROJECT_VERSION ${VERSION})
configure_file(${SOURCE_DIR}/cmake/version.h.in ${OUTPUT}.tmp @ONLY)
# copy_if_different keeps the timestamp when nothing changed, so nothing recompiles.
execute_process(COMMAND ${CMAKE_COMMAND} -E copy_if_different ${OUTPUT}.tmp ${OUTPUT})
file(REMOVE ${OUTPUT}.tmp)
