photorig_add_library(NAME photorig_fit
  SRCS fit.cpp inputs.cpp linear_fit.cpp lobe_fit.cpp metrics.cpp models.cpp normals.cpp residual_fit.cpp select.cpp stream_fit.cpp extended_models.cpp html_report.cpp bench.cpp
  PUBLIC_LINK photorig_core
  PRIVATE_LINK Ceres::ceres)
