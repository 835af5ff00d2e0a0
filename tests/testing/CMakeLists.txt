add_library(photorig_testing STATIC testing.cpp test_main.cpp)
target_include_directories(photorig_testing PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(photorig_testing PUBLIC GTest::gtest GTest::gmock photorig_core PRIVATE photorig_warnings)
