photorig_add_test(MODULE fit NAME blinn_phong SRCS blinn_phong_test.cpp LINK photorig_fit Ceres::ceres)
photorig_add_test(MODULE fit NAME ground_truth SRCS ground_truth_test.cpp LINK photorig_fit)
photorig_add_test(MODULE fit NAME extremes SRCS extremes_test.cpp LINK photorig_fit)
photorig_add_test(MODULE fit NAME real_data SRCS real_data_test.cpp LINK photorig_fit)
