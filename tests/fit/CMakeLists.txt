photorig_add_test(MODULE fit NAME blinn_phong SRCS blinn_phong_test.cpp LINK photorig_fit Ceres::ceres)
photorig_add_test(MODULE fit NAME ground_truth SRCS ground_truth_test.cpp LINK photorig_fit)
photorig_add_test(MODULE fit NAME extremes SRCS extremes_test.cpp LINK photorig_fit)
photorig_add_test(MODULE fit NAME real_data SRCS real_data_test.cpp LINK photorig_fit)
photorig_add_test(MODULE fit NAME select SRCS select_test.cpp LINK photorig_fit)
photorig_add_test(MODULE fit NAME extended_models SRCS extended_models_test.cpp LINK photorig_fit Ceres::ceres)
photorig_add_test(MODULE fit NAME stream_fit SRCS stream_fit_test.cpp LINK photorig_fit)
photorig_add_test(MODULE fit NAME export SRCS export_test.cpp LINK photorig_fit)
# The web export in a real client: OpenLIME in headless Chromium (tests/fit/openlime_test.sh).
# Not registered yet: its page posts no result (issue 17, open); run it by hand with
# PHOTORIG_DATA and PHOTORIG_BIN set while it is being fixed.
