# Tests mirror the modules: tests/<module>/ registers tests named "<module>/<name>".
add_subdirectory(testing)
foreach(module core rig-config sim capture calibration fit viewer cli e2e fuzz)
  if((module IN_LIST PHOTORIG_MODULES OR module STREQUAL "fuzz" OR module STREQUAL "e2e")
     AND EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${module}/CMakeLists.txt)
    add_subdirectory(${module})
  endif()
endforeach()
