# The whole pipeline, as `photorig demo` runs it, against the simulator's ground truth.
if(TARGET photorig AND TARGET photorigd)
  photorig_add_test(MODULE e2e NAME demo SRCS demo_test.cpp LINK photorig_core TIMEOUT 600)
  add_dependencies(test_e2e_demo photorig photorigd)
endif()

# A DIY dome's folder as a new user: simulate --diy, calibrate spheres, info, fit (no options).
if(TARGET photorig)
  photorig_add_test(MODULE e2e NAME diy_folder SRCS diy_folder_test.cpp LINK photorig_core TIMEOUT 300)
  add_dependencies(test_e2e_diy_folder photorig)
endif()

# Every report in a real browser (headless Chromium; skips without it): loads, draws its
# plots, escapes hostile names, and leaves screenshots in build/screenshots/.
if(TARGET photorig AND TARGET photorigd)
  add_test(NAME e2e/reports_browser COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/reports_browser.sh)
  set_tests_properties(e2e/reports_browser PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 900 LABELS "e2e"
    ENVIRONMENT "PHOTORIG_BIN=${PROJECT_BINARY_DIR}/bin;PHOTORIG_SCREENSHOT_DIR=${PROJECT_BINARY_DIR}/screenshots")
endif()

# `cmake --install` into a temporary prefix, then the installed `photorig demo`.
if(TARGET photorig AND TARGET photorigd)
  add_test(NAME e2e/install COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/install_test.sh)
  set_tests_properties(e2e/install PROPERTIES TIMEOUT 900 LABELS "e2e"
    ENVIRONMENT "PHOTORIG_BUILD_DIR=${PROJECT_BINARY_DIR}")
endif()
