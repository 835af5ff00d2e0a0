# The simulated rig: scene, renderer, camera pixel formats, and the writer of capture sets,
# recorded device sequences and ground truth (docs/simulator.md).
photorig_add_library(NAME photorig_sim
  SRCS material.cpp scene.cpp pixel_format.cpp sensor.cpp timeline.cpp truth.cpp simulate.cpp diy.cpp
  PUBLIC_LINK photorig_core photorig_rigconfig Eigen3::Eigen
  PRIVATE_LINK apriltag::apriltag Threads::Threads)
