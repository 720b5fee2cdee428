cmake_minimum_required(VERSION 3.18)
project(pavemap VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  set(CMAKE_CXX_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
endif()

option(PAVEMAP_BUILD_TESTS "Build the unit and end-to-end tests" ON)
option(PAVEMAP_BUILD_BENCHMARKS "Build the Google Benchmark kernels" ON)

# Dependencies: all from Debian 12 packages (scripts/install_deps.sh).
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc imgcodecs calib3d features2d video)
find_package(Ceres 2 REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(PkgConfig REQUIRED)
# Debian ships GeographicLib's find module under /usr/share/cmake/geographiclib.
list(APPEND CMAKE_MODULE_PATH /usr/share/cmake/geographiclib)
find_package(GeographicLib REQUIRED)
find_package(Threads REQUIRED)

include(cmake/PavemapHelpers.cmake)

# The git revision, for `pavemap --version`: regenerated on every build (cheap; the header
# only changes, and only cli_common.cc recompiles, when the revision does).
set(PAVEMAP_VERSION_HEADER ${CMAKE_CURRENT_BINARY_DIR}/generated/pavemap/version.h)
add_custom_target(pavemap_version
  COMMAND ${CMAKE_COMMAND} -DSOURCE_DIR=${CMAKE_CURRENT_SOURCE_DIR}
          -DOUTPUT=${PAVEMAP_VERSION_HEADER} -DVERSION=${PROJECT_VERSION}
          -P ${CMAKE_CURRENT_SOURCE_DIR}/cmake/generate_version.cmake
  BYPRODUCTS ${PAVEMAP_VERSION_HEADER}
  COMMENT "Stamping the git revision into version.h")
# Also at configure time, so that the header exists for any target that includes it.
execute_process(COMMAND ${CMAKE_COMMAND} -DSOURCE_DIR=${CMAKE_CURRENT_SOURCE_DIR}
                -DOUTPUT=${PAVEMAP_VERSION_HEADER} -DVERSION=${PROJECT_VERSION}
                -P ${CMAKE_CURRENT_SOURCE_DIR}/cmake/generate_version.cmake)

if(PAVEMAP_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
endif()
if(PAVEMAP_BUILD_BENCHMARKS)
  find_package(benchmark REQUIRED)
endif()

# Layers, bottom to top (see docs/architecture.md). Lower layers never include higher ones,
# and the link graph below enforces it.
add_subdirectory(src/core)
add_subdirectory(src/io)
add_subdirectory(src/geo)
add_subdirectory(src/stereo)
add_subdirectory(src/features)
add_subdirectory(src/ba)
add_subdirectory(src/vo)
add_subdirectory(src/mapping)
add_subdirectory(src/synth)
add_subdirectory(eval)
add_subdirectory(pipelines)
add_dependencies(pavemap pavemap_version)
if(PAVEMAP_BUILD_TESTS)
  add_subdirectory(tests)
endif()
if(PAVEMAP_BUILD_BENCHMARKS)
  add_subdirectory(benchmarks)
endif()
