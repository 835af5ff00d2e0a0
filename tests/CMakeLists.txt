# Tests mirror the modules: tests/<module>/ registers tests named "<module>/<name>".
add_subdirectory(testing)
foreach(module core rig-config sim capture calibration fit viewer cli e2e fuzz)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${module}/CMakeLists.txt)
    add_subdirectory(${module})
  endif()
endforeach()
