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
#                  [LABELS slow] [TIMEOUT 600])
# Registers with ctest as <folder>/<name>, e.g. io/flight_reader_test. Tests run from the
# project root so that ../shared/data resolves as in the README.
function(pavemap_add_test)
  cmake_parse_arguments(ARG "" "NAME;TIMEOUT" "SRCS;LINK_LIBS;LABELS" ${ARGN})
  file(RELATIVE_PATH folder ${PROJECT_SOURCE_DIR}/tests ${CMAKE_CURRENT_SOURCE_DIR})
  string(REPLACE "/" "_" prefix "${folder}")
  set(target "${prefix}_${ARG_NAME}")
  add_executable(${target} ${ARG_SRCS})
  target_compile_options(${target} PRIVATE -Wall -Wextra -Werror)
  target_include_directories(${target} PRIVATE ${PROJECT_SOURCE_DIR}/tests)
  target_link_libraries(${target} PRIVATE ${ARG_LINK_LIBS} pavemap_test_support GTest::gtest GTest::gmock)
  add_test(NAME ${folder}/${ARG_NAME} COMMAND ${target} WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
  set_tests_properties(${folder}/${ARG_NAME} PROPERTIES
    ENVIRONMENT "PAVEMAP_BINARY=$<TARGET_FILE:pavemap>;PAVEMAP_SOURCE_DIR=${PROJECT_SOURCE_DIR}")
  if(ARG_LABELS)
    set_tests_properties(${folder}/${ARG_NAME} PROPERTIES LABELS "${ARG_LABELS}")
  endif()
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
