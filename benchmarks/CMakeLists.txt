# Google Benchmark kernels, one folder per module with a hot stage (benchmarks/<module>/).
foreach(module core io geo stereo features ba vo mapping synth eval pipelines)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${module}/CMakeLists.txt)
    add_subdirectory(${module})
  endif()
endforeach()
