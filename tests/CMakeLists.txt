# Tests mirror the modules: tests/<module>/ registers tests named "<module>/<name>".
add_subdirectory(testing)
include(${CMAKE_CURRENT_SOURCE_DIR}/fuzz/FuzzTarget.cmake)
foreach(module core rig-config sim capture calibration fit viewer batch cli e2e fuzz)
  if((module IN_LIST PHOTORIG_MODULES OR module STREQUAL "fuzz" OR module STREQUAL "e2e")
     AND EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${module}/CMakeLists.txt)
    add_subdirectory(${module})
  endif()
endforeach()

# Style: every tracked C++ file as .clang-format makes it (skips with 77 without clang-format).
add_test(NAME style/clang-format COMMAND ${CMAKE_SOURCE_DIR}/scripts/check-format.sh)
set_tests_properties(style/clang-format PROPERTIES SKIP_RETURN_CODE 77 LABELS style)
# Style: no function of product code over 150 lines but those scripts/long-functions.allow names.
add_test(NAME style/long-functions COMMAND ${CMAKE_SOURCE_DIR}/scripts/long-functions.sh --allow
                                           ${CMAKE_SOURCE_DIR}/scripts/long-functions.allow)
set_tests_properties(style/long-functions PROPERTIES LABELS style)
