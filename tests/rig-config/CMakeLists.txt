photorig_add_test(MODULE rig-config NAME parser SRCS parser_test.cpp LINK photorig_rigconfig)
