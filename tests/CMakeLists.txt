# Shared helpers for tests (temporary directories, shared-data lookup).
add_library(pavemap_test_support STATIC support/test_support.cc)
target_include_directories(pavemap_test_support PUBLIC ${PROJECT_SOURCE_DIR}/tests)
target_link_libraries(pavemap_test_support PUBLIC pavemap_core GTest::gtest)

# One folder per module, mirroring src/.
foreach(module core io geo stereo features ba vo mapping synth eval pipelines)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${module}/CMakeLists.txt)
    add_subdirectory(${module})
  endif()
endforeach()
