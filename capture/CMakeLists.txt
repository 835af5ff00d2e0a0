# photorig_capture: LED and camera seams, the libgpiod and V4L2 backends, the fakes that
# replay recorded sequences, the sequencer, the capture-set writer and the daemon protocol.
# photorigd: the capture daemon. <gpiod.hpp> is included by gpio/gpiod_leds.cpp only.
photorig_add_library(NAME photorig_capture
  SRCS
    leds.cpp convert.cpp sequencer.cpp capture_writer.cpp capture_job.cpp backend.cpp thread_priority.cpp
    dir_fd.cpp
    gpio/gpiod_leds.cpp
    v4l2/v4l2_io.cpp v4l2/v4l2_camera.cpp v4l2/fake_v4l2_device.cpp
    replay/recording.cpp
    daemon/protocol.cpp daemon/client.cpp daemon/server.cpp
  PUBLIC_LINK photorig_core photorig_rigconfig nlohmann_json::nlohmann_json Threads::Threads
  PRIVATE_LINK PkgConfig::GPIOD opencv_core opencv_imgproc opencv_imgcodecs)

photorig_add_executable(NAME photorigd
  SRCS daemon/photorigd_main.cpp
  LINK photorig_capture CLI11::CLI11)
