photorig_add_test(MODULE fit NAME blinn_phong SRCS blinn_phong_test.cpp LINK photorig_fit Ceres::ceres)
photorig_add_test(MODULE fit NAME ground_truth SRCS ground_truth_test.cpp LINK photorig_fit)
photorig_add_test(MODULE fit NAME extremes SRCS extremes_test.cpp LINK photorig_fit)
photorig_add_test(MODULE fit NAME real_data SRCS real_data_test.cpp LINK photorig_fit)
photorig_add_test(MODULE fit NAME select SRCS select_test.cpp LINK photorig_fit)
photorig_add_test(MODULE fit NAME extended_models SRCS extended_models_test.cpp LINK photorig_fit Ceres::ceres)
photorig_add_test(MODULE fit NAME stream_fit SRCS stream_fit_test.cpp LINK photorig_fit)
photorig_add_test(MODULE fit NAME fit_report SRCS fit_report_test.cpp LINK photorig_fit)
photorig_add_test(MODULE fit NAME export SRCS export_test.cpp LINK photorig_fit)
# The web export in a real client: OpenLIME (../shared/tools/openlime) in headless Chromium
# (tests/fit/openlime_test.sh); skips without chromium, OpenLIME or the data. 12 cases: ptm,
# hsh3, phong+srf --reproject on diligent_ball and uw gray, diligent_ball's ptm, hsh3 and
# phong+srf fitted with --working-space display, uw gray's default fit (--model auto)
# re-projected, LayerBRDF on diligent_ball, --tiles deepzoom on uw gray (120–145 s with 8 cases
# on the shared 2-core box; 9 cases: 348 s at load 7; 12 cases: 292 s (ctest, 21:48) to about 470 s at load 5–7).
add_test(NAME fit/openlime_client COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/openlime_test.sh)
set_tests_properties(fit/openlime_client PROPERTIES
  SKIP_RETURN_CODE 77 TIMEOUT 900 LABELS "fit;client"
  ENVIRONMENT "PHOTORIG_DATA=${PHOTORIG_DATA_DIR};PHOTORIG_BIN=${PROJECT_BINARY_DIR}/bin")
