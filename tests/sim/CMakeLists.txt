photorig_add_test(MODULE sim NAME apriltag SRCS apriltag_test.cpp LINK photorig_sim apriltag::apriltag)
photorig_add_test(MODULE sim NAME physics SRCS physics_test.cpp LINK photorig_sim)
photorig_add_test(MODULE sim NAME simulate SRCS simulate_test.cpp LINK photorig_sim)
photorig_add_test(MODULE sim NAME stages SRCS stages_test.cpp LINK photorig_sim)
