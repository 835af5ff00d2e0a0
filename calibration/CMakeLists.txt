# photorig_calibration: tags, boards, intrinsics, board pose, lights (mirror spheres, rig,
# near-light triangulation), intensity and flat field, the calibration report.
# OpenCV and apriltag stay PRIVATE: no third-party type appears in our headers.
file(GLOB PHOTORIG_CALIBRATION_SRCS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
photorig_add_library(NAME photorig_calibration
  SRCS ${PHOTORIG_CALIBRATION_SRCS}
  PUBLIC_LINK photorig_core photorig_rigconfig
  PRIVATE_LINK opencv_core opencv_imgproc opencv_calib3d opencv_imgcodecs apriltag::apriltag)
