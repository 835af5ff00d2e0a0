cmake_minimum_required(VERSION 3.22)
project(photorig VERSION 0.1.0 LANGUAGES C CXX)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

option(PHOTORIG_WERROR "Treat warnings as errors (CI turns this on)" OFF)
option(PHOTORIG_BUILD_TESTS "Build the test suite" ON)
option(PHOTORIG_BUILD_BENCH "Build the benchmarks" ON)
option(PHOTORIG_BUILD_FUZZERS "Build libFuzzer targets (needs clang)" OFF)
set(PHOTORIG_DATA_DIR "${CMAKE_CURRENT_SOURCE_DIR}/../shared/data" CACHE PATH
    "Real test data (tests skip with 77 when absent); PHOTORIG_DATA overrides at run time")

list(APPEND CMAKE_MODULE_PATH "${CMAKE_CURRENT_SOURCE_DIR}/cmake")
include(Dependencies)
include(Warnings)
include(PhotorigLibrary)
include(PhotorigExecutable)
include(PhotorigTest)

if(PHOTORIG_BUILD_TESTS)
  enable_testing()
endif()

# Dependency layers: each folder only uses folders listed above it.
set(PHOTORIG_MODULES "core;rig-config;sim;capture;calibration;fit;viewer;cli" CACHE STRING
    "Modules to build (a subset for partial builds, e.g. \"core;rig-config\")")
foreach(module core rig-config sim capture calibration fit viewer cli)
  if(module IN_LIST PHOTORIG_MODULES AND EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${module}/CMakeLists.txt)
    add_subdirectory(${module})
  endif()
endforeach()
if(PHOTORIG_BUILD_TESTS)
  add_subdirectory(tests)
endif()
if(PHOTORIG_BUILD_BENCH)
  add_subdirectory(bench)
endif()
