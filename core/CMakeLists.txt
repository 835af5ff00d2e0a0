photorig_add_library(NAME photorig_core
  SRCS
    calibration_file.cpp capture_set.cpp dataset.cpp error.cpp fs.cpp image.cpp image_io.cpp
    json_util.cpp lights.cpp log.cpp material.cpp progress.cpp text_reader.cpp
    image_stream.cpp material_writer.cpp
  PUBLIC_LINK Eigen3::Eigen nlohmann_json::nlohmann_json Threads::Threads
  PRIVATE_LINK OpenImageIO::OpenImageIO JPEG::JPEG PNG::PNG)
