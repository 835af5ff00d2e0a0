photorig_add_test(MODULE capture NAME leds SRCS leds_test.cpp LINK photorig_capture TIMEOUT 60)
photorig_add_test(MODULE capture NAME v4l2 SRCS v4l2_test.cpp LINK photorig_capture opencv_core opencv_imgcodecs TIMEOUT 60)
photorig_add_test(MODULE capture NAME sequencer SRCS sequencer_test.cpp LINK photorig_capture TIMEOUT 120)
photorig_add_test(MODULE capture NAME daemon SRCS daemon_test.cpp LINK photorig_capture TIMEOUT 180)
add_dependencies(test_capture_daemon photorigd)
photorig_add_test(MODULE capture NAME daemon-kill SRCS daemon_kill_test.cpp LINK photorig_capture TIMEOUT 240)
add_dependencies(test_capture_daemon_kill photorigd)
if(TARGET photorig_sim)
  photorig_add_test(MODULE capture NAME sim-replay SRCS sim_replay_test.cpp LINK photorig_capture photorig_sim TIMEOUT 120)
  add_dependencies(test_capture_sim_replay photorigd)
endif()
# CliClientStartsListsAndSwitches runs build/bin/photorig when it exists (a full build) and
# skips otherwise; no dependency here, so building this test does not build every module.
