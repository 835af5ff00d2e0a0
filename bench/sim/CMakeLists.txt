add_executable(bench_sim sim_bench.cpp)
target_link_libraries(bench_sim PRIVATE photorig_sim benchmark::benchmark photorig_warnings)
set_target_properties(bench_sim PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bench)
