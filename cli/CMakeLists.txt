# The photorig command: one file per subcommand (cli/*.cpp), linking every module library
# that exists in this build.
file(GLOB PHOTORIG_CLI_SRCS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
set(PHOTORIG_CLI_LIBS photorig_core CLI11::CLI11)
foreach(lib photorig_rigconfig photorig_sim photorig_capture photorig_calibration photorig_fit photorig_viewer photorig_batch)
  if(TARGET ${lib})
    list(APPEND PHOTORIG_CLI_LIBS ${lib})
  endif()
endforeach()
photorig_add_executable(NAME photorig SRCS ${PHOTORIG_CLI_SRCS} LINK ${PHOTORIG_CLI_LIBS})
