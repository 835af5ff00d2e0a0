# Google Benchmark binaries of the capture path (figures in docs/benchmarks.md, "Capture").
add_executable(bench_capture capture_bench.cpp)
target_link_libraries(bench_capture PRIVATE photorig_warnings photorig_capture benchmark::benchmark)
set_target_properties(bench_capture PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bench)
