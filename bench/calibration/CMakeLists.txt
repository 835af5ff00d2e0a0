# Tag detection speed against corner accuracy over quad_decimate × refine_edges
# (docs/benchmarks.md, "Calibration").
add_executable(bench_calibration_tags tags_bench.cpp ${PROJECT_SOURCE_DIR}/tests/calibration/synthetic.cpp)
target_link_libraries(bench_calibration_tags PRIVATE photorig_warnings photorig_calibration benchmark::benchmark)
set_target_properties(bench_calibration_tags PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bench)
