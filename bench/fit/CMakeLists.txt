# Google Benchmark binaries of the fit (figures in docs/benchmarks.md, "Fit").
add_executable(bench_fit fit_bench.cpp)
target_link_libraries(bench_fit PRIVATE photorig_warnings photorig_fit benchmark::benchmark)
target_compile_definitions(bench_fit PRIVATE PHOTORIG_DEFAULT_DATA="${PHOTORIG_DATA_DIR}")
set_target_properties(bench_fit PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bench)
