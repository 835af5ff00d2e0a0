# Parser fuzzing. The default suite replays the corpus (any compiler); real fuzzing needs
# clang-14 + libfuzzer-14-dev: tests/fuzz/run-fuzzers.sh builds and runs them.
add_library(photorig_fuzz_targets STATIC fuzz_targets.cpp)
target_include_directories(photorig_fuzz_targets PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(photorig_fuzz_targets PUBLIC photorig_core photorig_rigconfig PRIVATE photorig_warnings)
photorig_add_test(MODULE fuzz NAME corpus_replay SRCS corpus_replay.cpp LINK photorig_fuzz_targets)

if(PHOTORIG_BUILD_FUZZERS)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "PHOTORIG_BUILD_FUZZERS needs clang (CXX=clang++-14); install clang-14 libfuzzer-14-dev")
  endif()
  foreach(target FuzzLp FuzzCaptureJson FuzzCalibrationJson FuzzVectorLines FuzzRigYaml)
    string(TOLOWER ${target} exe)
    add_executable(${exe} fuzz_main.cpp)
    target_compile_definitions(${exe} PRIVATE PHOTORIG_FUZZ_TARGET=${target})
    target_compile_options(${exe} PRIVATE -fsanitize=fuzzer,address,undefined)
    target_link_options(${exe} PRIVATE -fsanitize=fuzzer,address,undefined)
    target_link_libraries(${exe} PRIVATE photorig_fuzz_targets)
    set_target_properties(${exe} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/fuzz)
  endforeach()
endif()

# The photorigd protocol target (fuzz_daemon.cpp, FuzzDaemonProtocol) needs photorig_capture:
# its own library, replay test and fuzzer, where the capture module is built. The fuzzer is
# registered with photorig_add_fuzz_target where that helper exists (then run-fuzzers.sh runs
# it with the others); otherwise it is built here, with photorig_capture instrumented too
# (the daemon's framing and dispatch are what it explores).
if(TARGET photorig_capture)
  add_library(photorig_fuzz_daemon STATIC fuzz_daemon.cpp)
  target_include_directories(photorig_fuzz_daemon PUBLIC ${PROJECT_SOURCE_DIR})
  target_link_libraries(photorig_fuzz_daemon PUBLIC photorig_capture PRIVATE photorig_warnings)
  photorig_add_test(MODULE fuzz NAME daemon-corpus-replay SRCS daemon_corpus_replay.cpp LINK photorig_fuzz_daemon
    TIMEOUT 120)
  if(COMMAND photorig_add_fuzz_target)
    photorig_add_fuzz_target(FUNCTION FuzzDaemonProtocol CORPUS daemon_protocol LIB photorig_fuzz_daemon)
  elseif(PHOTORIG_BUILD_FUZZERS)
    foreach(lib photorig_capture photorig_fuzz_daemon)
      target_compile_options(${lib} PRIVATE -fsanitize=fuzzer-no-link,address,undefined)
      target_link_options(${lib} INTERFACE -fsanitize=address,undefined)
    endforeach()
    add_executable(fuzzdaemonprotocol fuzz_main.cpp)
    target_compile_definitions(fuzzdaemonprotocol PRIVATE PHOTORIG_FUZZ_TARGET=FuzzDaemonProtocol)
    target_compile_options(fuzzdaemonprotocol PRIVATE -fsanitize=fuzzer,address,undefined)
    target_link_options(fuzzdaemonprotocol PRIVATE -fsanitize=fuzzer,address,undefined)
    target_link_libraries(fuzzdaemonprotocol PRIVATE photorig_fuzz_daemon)
    set_target_properties(fuzzdaemonprotocol PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/fuzz)
  endif()
endif()
