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
