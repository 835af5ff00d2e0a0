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

# The photorigd protocol target (fuzz_daemon.cpp) needs photorig_capture: its own replay test
# and fuzzer, built where the capture module is. Its fuzzer instruments photorig_capture too
# (the daemon's framing and dispatch are what it explores).
if(TARGET photorig_capture)
  photorig_add_test(MODULE fuzz NAME daemon-corpus-replay SRCS daemon_corpus_replay.cpp fuzz_daemon.cpp
    LINK photorig_capture TIMEOUT 120)
  if(PHOTORIG_BUILD_FUZZERS)
    target_compile_options(photorig_capture PRIVATE -fsanitize=fuzzer-no-link,address,undefined)
    target_link_options(photorig_capture INTERFACE -fsanitize=address,undefined)
    add_executable(fuzzdaemonprotocol fuzz_daemon.cpp)
    target_include_directories(fuzzdaemonprotocol PRIVATE ${PROJECT_SOURCE_DIR})
    target_compile_definitions(fuzzdaemonprotocol PRIVATE PHOTORIG_FUZZ_DAEMON_MAIN)
    target_compile_options(fuzzdaemonprotocol PRIVATE -fsanitize=fuzzer,address,undefined)
    target_link_options(fuzzdaemonprotocol PRIVATE -fsanitize=fuzzer,address,undefined)
    target_link_libraries(fuzzdaemonprotocol PRIVATE photorig_capture photorig_warnings)
    set_target_properties(fuzzdaemonprotocol PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/fuzz)
  endif()
endif()
