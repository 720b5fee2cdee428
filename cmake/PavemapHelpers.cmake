# pavemap_add_library(NAME pavemap_core SRCS a.cc b.cc PUBLIC_LINK_LIBS ... PRIVATE_LINK_LIBS ...)
# One library per module folder, sources listed by name. Warnings are errors on our own code.
function(pavemap_add_library)
  cmake_parse_arguments(ARG "" "NAME" "SRCS;PUBLIC_LINK_LIBS;PRIVATE_LINK_LIBS" ${ARGN})
  add_library(${ARG_NAME} STATIC ${ARG_SRCS})
  target_include_directories(${ARG_NAME} PUBLIC
    ${PROJECT_SOURCE_DIR}/src ${PROJECT_SOURCE_DIR} ${PROJECT_BINARY_DIR}/generated)
  target_compile_options(${ARG_NAME} PRIVATE -Wall -Wextra -Werror)
  target_link_libraries(${ARG_NAME} PUBLIC ${ARG_PUBLIC_LINK_LIBS} PRIVATE ${ARG_PRIVATE_LINK_LIBS})
endfunction()

# pavemap_add_test(NAME flight_reader_test SRCS flight_reader_test.cc LINK_LIBS pavemap_io
#                  [LABELS slow] [TIMEOUT 600] [USES_CLI])
# USES_CLI: the test runs the pavemap binary (implied for tests/pipelines/).
# Registers with ctest as <folder>/<name>, e.g. io/flight_reader_test. Tests run from the
# project root so that ../shared/data resolves as in the README.
function(pavemap_add_test)
  cmake_parse_arguments(ARG "USES_CLI" "NAME;TIMEOUT" "SRCS;LINK_LIBS;LABELS" ${ARGN})
  file(RELATIVE_PATH folder ${PROJECT_SOURCE_DIR}/tests ${CMAKE_CURRENT_SOURCE_DIR})
  string(REPLACE "/" "_" prefix "${folder}")
  set(target "${prefix}_${ARG_NAME}")
  add_executable(${target} ${ARG_SRCS})
  target_compile_options(${target} PRIVATE -Wall -Wextra -Werror)
  target_include_directories(${target} PRIVATE ${PROJECT_SOURCE_DIR}/tests)
  # gtest_main unless the test defines its own main (a static library member is only pulled
  # in when main is still undefined).
  target_link_libraries(${target} PRIVATE ${ARG_LINK_LIBS} pavemap_test_support GTest::gtest
                        GTest::gmock GTest::gtest_main)
  # Tests that run the CLI (PavemapBinary(), from PAVEMAP_BINARY) depend on the pavemap
  # target, so `cmake --build --target <test>` never runs a stale or missing binary. Only
  # those: the binary links every module, and a unit test of one module must stay buildable
  # while another module is half-written. tests/pipelines/ always runs the CLI.
  if(ARG_USES_CLI OR folder MATCHES "^pipelines")
    add_dependencies(${target} pavemap)
  endif()
  add_test(NAME ${folder}/${ARG_NAME} COMMAND ${target} WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
  set_tests_properties(${folder}/${ARG_NAME} PROPERTIES
    ENVIRONMENT "PAVEMAP_BINARY=$<TARGET_FILE:pavemap>;PAVEMAP_SOURCE_DIR=${PROJECT_SOURCE_DIR}")
  # Unlabelled tests are "unit" (fast), so `ctest -L unit` / `-LE slow` pick the quick set.
  if(NOT ARG_LABELS)
    set(ARG_LABELS unit)
  endif()
  set_tests_properties(${folder}/${ARG_NAME} PROPERTIES LABELS "${ARG_LABELS}")
  if(ARG_TIMEOUT)
    set_tests_properties(${folder}/${ARG_NAME} PROPERTIES TIMEOUT ${ARG_TIMEOUT})
  else()
    set_tests_properties(${folder}/${ARG_NAME} PROPERTIES TIMEOUT 300)
  endif()
endfunction()

# pavemap_add_benchmark(NAME stereo_bench SRCS stereo_bench.cc LINK_LIBS pavemap_stereo)
function(pavemap_add_benchmark)
  cmake_parse_arguments(ARG "" "NAME" "SRCS;LINK_LIBS" ${ARGN})
  add_executable(${ARG_NAME} ${ARG_SRCS})
  target_compile_options(${ARG_NAME} PRIVATE -Wall -Wextra -Werror)
  target_link_libraries(${ARG_NAME} PRIVATE ${ARG_LINK_LIBS} benchmark::benchmark)
endfunction()
