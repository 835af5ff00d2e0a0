# Viewer tests. CPU-only ones run anywhere; the GL ones run under `xvfb-run -a` with Mesa's
# software rasteriser and skip (77) only when no OpenGL 3.3 context can be created.
photorig_add_test(MODULE viewer NAME layout SRCS layout_test.cpp LINK photorig_viewer)

set(viewer_gl_link photorig_viewer PkgConfig::EPOXY)
if(TARGET photorig_fit)
  list(APPEND viewer_gl_link photorig_fit)
endif()
# Not photorig_add_test: this binary's CTest command is `xvfb-run -a <binary>` where xvfb-run
# exists (24-bit screen: the default 8-bit one has no GLX visual for a 3.3 context). The
# properties mirror cmake/PhotorigTest.cmake.
add_executable(test_viewer_gl gl_test.cpp)
target_link_libraries(test_viewer_gl PRIVATE photorig_warnings photorig_testing ${viewer_gl_link})
set_target_properties(test_viewer_gl PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/tests)
if(TARGET photorig_fit)
  target_compile_definitions(test_viewer_gl PRIVATE PHOTORIG_HAVE_FIT=1)
endif()
if(TARGET photorig)
  add_dependencies(test_viewer_gl photorig)  # the CLI tests run bin/photorig
endif()
find_program(PHOTORIG_XVFB_RUN xvfb-run)
if(PHOTORIG_XVFB_RUN)
  add_test(NAME viewer/gl COMMAND ${PHOTORIG_XVFB_RUN} -a -s "-noreset -screen 0 1920x1080x24" $<TARGET_FILE:test_viewer_gl>)
else()
  add_test(NAME viewer/gl COMMAND test_viewer_gl)
endif()
set_tests_properties(viewer/gl PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 600 LABELS "viewer;gl"
  ENVIRONMENT "PHOTORIG_DATA=${PHOTORIG_DATA_DIR};PHOTORIG_SOURCE_DIR=${PROJECT_SOURCE_DIR};PHOTORIG_BIN=${PROJECT_BINARY_DIR}/bin;LIBGL_ALWAYS_SOFTWARE=1")
