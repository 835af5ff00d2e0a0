photorig_add_test(MODULE rig-config NAME parser SRCS parser_test.cpp LINK photorig_rigconfig)
photorig_add_test(MODULE rig-config NAME recording-plan SRCS recording_plan_test.cpp LINK photorig_rigconfig)
