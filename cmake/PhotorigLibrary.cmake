# photorig_add_library(NAME <target> SRCS ... [PUBLIC_LINK ...] [PRIVATE_LINK ...])
# One folder, one library. Headers are included as "module/header.h" from the source root.
function(photorig_add_library)
  cmake_parse_arguments(ARG "" "NAME" "SRCS;PUBLIC_LINK;PRIVATE_LINK" ${ARGN})
  add_library(${ARG_NAME} STATIC ${ARG_SRCS})
  target_include_directories(${ARG_NAME} PUBLIC ${PROJECT_SOURCE_DIR})
  target_link_libraries(${ARG_NAME} PUBLIC ${ARG_PUBLIC_LINK} PRIVATE photorig_warnings ${ARG_PRIVATE_LINK})
  set_target_properties(${ARG_NAME} PROPERTIES POSITION_INDEPENDENT_CODE ON)
endfunction()
