photorig_add_test(MODULE batch NAME manifest SRCS manifest_test.cpp LINK photorig_batch)
photorig_add_test(MODULE batch NAME runner SRCS runner_test.cpp LINK photorig_batch)
add_test(NAME batch/local COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/local_test.sh)
add_test(NAME batch/slurm COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/slurm_test.sh)
set_tests_properties(batch/local batch/slurm PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 900 LABELS "batch"
  ENVIRONMENT "PHOTORIG_BIN=${PROJECT_BINARY_DIR}/bin")
