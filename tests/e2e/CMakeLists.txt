# The whole pipeline, as `photorig demo` runs it, against the simulator's ground truth.
if(TARGET photorig AND TARGET photorigd)
  photorig_add_test(MODULE e2e NAME demo SRCS demo_test.cpp LINK photorig_core TIMEOUT 600)
  add_dependencies(test_e2e_demo photorig photorigd)
endif()
