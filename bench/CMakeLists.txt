# Benchmarks: bench/<module>/ holds Google Benchmark binaries (docs/benchmarks.md has the figures).
foreach(module core sim capture calibration fit viewer)
  if(module IN_LIST PHOTORIG_MODULES AND EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${module}/CMakeLists.txt)
    add_subdirectory(${module})
  endif()
endforeach()
