# Frames per second of the relighting shaders at 1920x1080. Needs a display: run it as
#   xvfb-run -a -s "-noreset -screen 0 1920x1080x24" <build>/bench/bench_viewer
add_executable(bench_viewer bench_viewer.cpp)
target_link_libraries(bench_viewer PRIVATE photorig_warnings photorig_viewer benchmark::benchmark)
set_target_properties(bench_viewer PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bench)
