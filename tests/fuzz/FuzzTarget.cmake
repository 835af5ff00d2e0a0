# photorig_add_fuzz_target(FUNCTION FuzzX CORPUS dir LIB library): one libFuzzer binary
# (build-fuzz/fuzz/fuzzx) for the function FuzzX(std::string_view) of `library`, seeded from
# tests/fuzz/corpus/<dir>/. Every target is listed in build-fuzz/fuzz/targets.txt ("dir exe"
# a line), which run-fuzzers.sh runs, and built by the target `fuzzers`. Other test folders
# (the daemon's) call it too: tests/CMakeLists.txt includes this file before any of them.
set_property(GLOBAL PROPERTY PHOTORIG_FUZZ_MANIFEST "")
if(PHOTORIG_BUILD_FUZZERS)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "PHOTORIG_BUILD_FUZZERS needs clang (CXX=clang++-14); install clang-14 libfuzzer-14-dev")
  endif()
  add_custom_target(fuzzers)
endif()
function(photorig_add_fuzz_target)
  cmake_parse_arguments(F "" "FUNCTION;CORPUS;LIB" "" ${ARGN})
  if(NOT PHOTORIG_BUILD_FUZZERS)
    return()
  endif()
  string(TOLOWER ${F_FUNCTION} exe)
  add_executable(${exe} ${PROJECT_SOURCE_DIR}/tests/fuzz/fuzz_main.cpp)
  target_compile_definitions(${exe} PRIVATE PHOTORIG_FUZZ_TARGET=${F_FUNCTION})
  target_compile_options(${exe} PRIVATE -fsanitize=fuzzer,address,undefined)
  target_link_options(${exe} PRIVATE -fsanitize=fuzzer,address,undefined)
  target_link_libraries(${exe} PRIVATE ${F_LIB})
  set_target_properties(${exe} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/fuzz)
  add_dependencies(fuzzers ${exe})
  set_property(GLOBAL APPEND_STRING PROPERTY PHOTORIG_FUZZ_MANIFEST "${F_CORPUS} ${exe}\n")
  get_property(manifest GLOBAL PROPERTY PHOTORIG_FUZZ_MANIFEST)
  file(WRITE ${PROJECT_BINARY_DIR}/fuzz/targets.txt "${manifest}")
endfunction()

