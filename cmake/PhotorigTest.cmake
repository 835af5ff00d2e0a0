# photorig_add_test(MODULE <module> NAME <name> SRCS ... [LINK ...] [LABELS ...] [TIMEOUT s])
# Registers a GoogleTest binary as one CTest test named "<module>/<name>", so that
# `ctest -R fit/` selects one module. Exit code 77 means "skipped" (absent data/hardware);
# tests call GTEST_SKIP() for that, and tests/testing/test_main.cpp turns "every test skipped"
# into 77.
function(photorig_add_test)
  cmake_parse_arguments(ARG "" "MODULE;NAME;TIMEOUT" "SRCS;LINK;LABELS;ENVIRONMENT" ${ARGN})
  set(target test_${ARG_MODULE}_${ARG_NAME})
  string(REPLACE "-" "_" target ${target})
  add_executable(${target} ${ARG_SRCS})
  target_link_libraries(${target} PRIVATE photorig_warnings photorig_testing ${ARG_LINK})
  set_target_properties(${target} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/tests)
  add_test(NAME ${ARG_MODULE}/${ARG_NAME} COMMAND ${target})
  if(NOT ARG_TIMEOUT)
    set(ARG_TIMEOUT 300)
  endif()
  set_tests_properties(${ARG_MODULE}/${ARG_NAME} PROPERTIES
    SKIP_RETURN_CODE 77 TIMEOUT ${ARG_TIMEOUT} LABELS "${ARG_MODULE};${ARG_LABELS}"
    ENVIRONMENT "PHOTORIG_DATA=${PHOTORIG_DATA_DIR};PHOTORIG_SOURCE_DIR=${PROJECT_SOURCE_DIR};PHOTORIG_BIN=${PROJECT_BINARY_DIR}/bin;${ARG_ENVIRONMENT}")
endfunction()
