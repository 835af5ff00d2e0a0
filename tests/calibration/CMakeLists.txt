# Calibration tests: synthetic ground truth (always run) and real photographs (skip with 77
# when ../shared/data is absent).
photorig_add_test(MODULE calibration NAME tags_boards SRCS tags_boards_test.cpp LINK photorig_calibration)
photorig_add_test(MODULE calibration NAME synthetic SRCS synthetic_test.cpp synthetic.cpp LINK photorig_calibration)
photorig_add_test(MODULE calibration NAME sphere_refine SRCS sphere_refine_test.cpp synthetic.cpp LINK photorig_calibration)
photorig_add_test(MODULE calibration NAME capture SRCS capture_test.cpp synthetic.cpp LINK photorig_calibration)
photorig_add_test(MODULE calibration NAME real_tags SRCS real_tags_test.cpp LINK photorig_calibration LABELS real-data)
photorig_add_test(MODULE calibration NAME real_chessboard SRCS real_chessboard_test.cpp LINK photorig_calibration LABELS real-data)
photorig_add_test(MODULE calibration NAME real_spheres SRCS real_spheres_test.cpp LINK photorig_calibration LABELS real-data)
if(TARGET photorig_sim)
  photorig_add_test(MODULE calibration NAME simulated_rig SRCS sim_test.cpp LINK photorig_calibration photorig_sim)
endif()
photorig_add_test(MODULE calibration NAME sample_mask SRCS sample_mask_test.cpp LINK photorig_calibration)
