# Parser fuzzing. The default suite replays the corpus (any compiler); real fuzzing needs
# clang-14 + libfuzzer-14-dev: tests/fuzz/run-fuzzers.sh builds and runs every target.
add_library(photorig_fuzz_targets STATIC fuzz_targets.cpp)
target_include_directories(photorig_fuzz_targets PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(photorig_fuzz_targets PUBLIC photorig_core photorig_rigconfig OpenEXR::OpenEXR
                      PRIVATE photorig_warnings)
set(PHOTORIG_FUZZ_REPLAY_LIBS photorig_fuzz_targets)
# Targets for the readers of sim, calibration and capture, when those modules are built.
if(TARGET photorig_sim AND TARGET photorig_calibration AND TARGET photorig_capture)
  add_library(photorig_fuzz_module_targets STATIC fuzz_module_targets.cpp)
  target_link_libraries(photorig_fuzz_module_targets PUBLIC photorig_fuzz_targets photorig_sim photorig_calibration
                        photorig_capture PRIVATE photorig_warnings)
  list(APPEND PHOTORIG_FUZZ_REPLAY_LIBS photorig_fuzz_module_targets)
  set(PHOTORIG_FUZZ_MODULE_TARGETS ON)
endif()
photorig_add_test(MODULE fuzz NAME corpus_replay SRCS corpus_replay.cpp LINK ${PHOTORIG_FUZZ_REPLAY_LIBS})
if(PHOTORIG_FUZZ_MODULE_TARGETS)
  target_compile_definitions(test_fuzz_corpus_replay PRIVATE PHOTORIG_FUZZ_MODULE_TARGETS=1)
endif()

# Fuzz binaries (photorig_add_fuzz_target: tests/fuzz/FuzzTarget.cmake, included by tests/).
foreach(pair lp:FuzzLp capture_json:FuzzCaptureJson calibration_json:FuzzCalibrationJson
             vector_lines:FuzzVectorLines rig_yaml:FuzzRigYaml material_header:FuzzMaterialHeader
             material_exr:FuzzMaterialExr png_inflate:FuzzPngInflate image_file:FuzzImageFile)
  string(REPLACE ":" ";" pair ${pair})
  list(GET pair 0 corpus)
  list(GET pair 1 function)
  photorig_add_fuzz_target(FUNCTION ${function} CORPUS ${corpus} LIB photorig_fuzz_targets)
endforeach()
if(PHOTORIG_FUZZ_MODULE_TARGETS)
  foreach(pair sim_material:FuzzSimMaterial board_json:FuzzBoardJson recording:FuzzRecording)
    string(REPLACE ":" ";" pair ${pair})
    list(GET pair 0 corpus)
    list(GET pair 1 function)
    photorig_add_fuzz_target(FUNCTION ${function} CORPUS ${corpus} LIB photorig_fuzz_module_targets)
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
