# Google Benchmark binaries of the fit (figures in docs/benchmarks.md, "Fit").
add_executable(bench_fit fit_bench.cpp)
target_link_libraries(bench_fit PRIVATE photorig_warnings photorig_fit benchmark::benchmark)
target_compile_definitions(bench_fit PRIVATE PHOTORIG_DEFAULT_DATA="${PHOTORIG_DATA_DIR}"
                                            PHOTORIG_BINARY="$<TARGET_FILE:photorig>")
add_dependencies(bench_fit photorig)  # BM_DefaultOverPaper runs the command
set_target_properties(bench_fit PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bench)

# The streaming-fit benchmark's data: a synthetic 41 × 4608×2592 JPEG set (bench/fit/big_jpeg.sh).
add_executable(make_jpeg_set make_jpeg_set.cpp)
target_link_libraries(make_jpeg_set PRIVATE photorig_warnings OpenImageIO::OpenImageIO)
set_target_properties(make_jpeg_set PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bench)
