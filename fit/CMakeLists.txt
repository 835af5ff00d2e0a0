photorig_add_library(NAME photorig_fit
  SRCS fit.cpp fit_report.cpp inputs.cpp linear_fit.cpp lobe_fit.cpp metrics.cpp models.cpp normals.cpp residual_fit.cpp select.cpp stream_fit.cpp tiles.cpp extended_models.cpp html_report.cpp bench.cpp
    export/display.cpp export/jpeg.cpp export/web.cpp export/legacy.cpp export/maps.cpp export/deepzoom.cpp
    export/export.cpp
  PUBLIC_LINK photorig_core
  PRIVATE_LINK Ceres::ceres JPEG::JPEG PkgConfig::VIPS)
