photorig_add_library(NAME photorig_core
  SRCS
    calibration_file.cpp capture_set.cpp dataset.cpp error.cpp fs.cpp image.cpp image_io.cpp
    hdr.cpp json_util.cpp lights.cpp log.cpp material.cpp material_model.cpp blend.cpp progress.cpp text_reader.cpp
    image_stream.cpp material_writer.cpp oiio_loader.cpp html_report.cpp svg_plot.cpp report_pages.cpp exif.cpp relight_files.cpp subprocess.cpp exr_check.cpp
  PUBLIC_LINK Eigen3::Eigen nlohmann_json::nlohmann_json Threads::Threads
  PRIVATE_LINK JPEG::JPEG PNG::PNG PkgConfig::LIBDEFLATE OpenEXR::OpenEXR ${CMAKE_DL_LIBS})

# OpenImageIO lives in a module that core loads on first use (core/oiio_module.h): linking it
# into every program cost ~0.2-0.3 s of start-up (its ~260 shared libraries).
add_library(photorig_oiio MODULE oiio_module.cpp)
target_include_directories(photorig_oiio PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(photorig_oiio PRIVATE photorig_warnings OpenImageIO::OpenImageIO)
set_target_properties(photorig_oiio PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/lib)
add_dependencies(photorig_core photorig_oiio)
# The loader looks at the module's build location first (then beside the executable, ../lib, the
# library path); only this one file sees the absolute path.
set_source_files_properties(oiio_loader.cpp PROPERTIES
  COMPILE_DEFINITIONS "PHOTORIG_OIIO_MODULE_PATH=\"$<TARGET_FILE:photorig_oiio>\"")
