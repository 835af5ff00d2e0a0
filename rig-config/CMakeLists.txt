# The rig description: schema, strict parser and the example rigs (compiled in as the
# bundled rigs, so `photorig simulate dome-24` works from any directory).
set(PHOTORIG_EXAMPLE_RIGS arc-8 dome-24 dome-40)
set(PHOTORIG_BUNDLED_RIGS "")
foreach(rig ${PHOTORIG_EXAMPLE_RIGS})
  set(yaml ${CMAKE_CURRENT_SOURCE_DIR}/${rig}.yaml)
  set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${yaml})
  file(READ ${yaml} text)
  string(APPEND PHOTORIG_BUNDLED_RIGS "      {\"${rig}\", R\"photorig_yaml(${text})photorig_yaml\"},\n")
endforeach()
configure_file(bundled_rigs.cpp.in ${CMAKE_CURRENT_BINARY_DIR}/bundled_rigs.cpp @ONLY)

photorig_add_library(NAME photorig_rigconfig
  SRCS rig.cpp rig_json.cpp plan.cpp recording.cpp ${CMAKE_CURRENT_BINARY_DIR}/bundled_rigs.cpp
  PUBLIC_LINK photorig_core Eigen3::Eigen nlohmann_json::nlohmann_json
  PRIVATE_LINK yaml-cpp)
