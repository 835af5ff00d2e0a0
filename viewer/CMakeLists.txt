# photorig_viewer: real-time relighting (GLFW + OpenGL 3.3 core through libepoxy). GLFW and
# epoxy are PRIVATE: no GL header reaches users of viewer/*.h.
photorig_add_library(NAME photorig_viewer
  SRCS font.cpp gl_context.cpp gl_texture.cpp material_layout.cpp renderer.cpp shaders.cpp viewer.cpp
  PUBLIC_LINK photorig_core
  PRIVATE_LINK glfw PkgConfig::EPOXY)
