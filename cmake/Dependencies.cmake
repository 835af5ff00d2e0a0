# Every third-party dependency is found here, and only here. A missing one stops
# configure with the Debian package that provides it (scripts/setup.sh installs them all).

function(photorig_require found name package)
  if(NOT ${found})
    message(FATAL_ERROR "photorig: ${name} not found. Install the Debian package '${package}' "
                        "(or run scripts/setup.sh, which installs every dependency).")
  endif()
endfunction()

find_package(Threads REQUIRED)
find_package(PkgConfig QUIET)
photorig_require(PkgConfig_FOUND "pkg-config" "pkg-config")

find_package(Eigen3 3.3 QUIET NO_MODULE)
photorig_require(Eigen3_FOUND "Eigen3" "libeigen3-dev")

find_package(OpenCV QUIET COMPONENTS core imgproc imgcodecs calib3d)
photorig_require(OpenCV_FOUND "OpenCV" "libopencv-dev")

find_package(apriltag QUIET PATHS /usr/share/apriltag/cmake)
photorig_require(apriltag_FOUND "AprilTag" "libapriltag-dev")

pkg_check_modules(GPIOD QUIET IMPORTED_TARGET libgpiodcxx)
photorig_require(GPIOD_FOUND "libgpiod (C++ bindings)" "libgpiod-dev")

pkg_check_modules(V4L2 QUIET IMPORTED_TARGET libv4l2)
photorig_require(V4L2_FOUND "libv4l2" "libv4l-dev")
include(CheckIncludeFileCXX)
check_include_file_cxx(linux/videodev2.h PHOTORIG_HAVE_VIDEODEV2)
photorig_require(PHOTORIG_HAVE_VIDEODEV2 "linux/videodev2.h" "linux-libc-dev")

find_package(Ceres QUIET)
photorig_require(Ceres_FOUND "Ceres Solver" "libceres-dev")

find_package(OpenImageIO QUIET CONFIG)
photorig_require(OpenImageIO_FOUND "OpenImageIO" "libopenimageio-dev")

# OpenEXR, directly: core/material_writer.cpp writes material EXRs without OpenImageIO (which
# core loads lazily, core/oiio_module.h).
find_package(OpenEXR QUIET CONFIG)
photorig_require(OpenEXR_FOUND "OpenEXR" "libopenexr-dev")

# libjpeg(-turbo), directly: core/image_stream.cpp streams and DCT-scales large JPEGs.
find_package(JPEG QUIET)
photorig_require(JPEG_FOUND "libjpeg" "libjpeg-dev")

# libpng, directly: core/image_io.cpp decodes 8/16-bit PNGs row by row (LoadStack's hot path).
find_package(PNG QUIET)
photorig_require(PNG_FOUND "libpng" "libpng-dev")
# libdeflate, directly: core/image_io.cpp inflates a stack's PNGs in one call (~2.5x zlib).
pkg_check_modules(LIBDEFLATE QUIET IMPORTED_TARGET libdeflate)
photorig_require(LIBDEFLATE_FOUND "libdeflate" "libdeflate-dev")

# libvips, directly: fit/export/deepzoom.cpp writes deepzoom pyramids (dzsave).
pkg_check_modules(VIPS QUIET IMPORTED_TARGET vips)
photorig_require(VIPS_FOUND "libvips" "libvips-dev")

find_package(glfw3 3.3 QUIET)
photorig_require(glfw3_FOUND "GLFW 3.3" "libglfw3-dev")
pkg_check_modules(EPOXY QUIET IMPORTED_TARGET epoxy)
photorig_require(EPOXY_FOUND "libepoxy" "libepoxy-dev")

find_package(yaml-cpp QUIET)
photorig_require(yaml-cpp_FOUND "yaml-cpp" "libyaml-cpp-dev")

find_package(nlohmann_json 3 QUIET)
photorig_require(nlohmann_json_FOUND "nlohmann-json" "nlohmann-json3-dev")

find_package(CLI11 QUIET CONFIG)
photorig_require(CLI11_FOUND "CLI11" "libcli11-dev")

if(PHOTORIG_BUILD_TESTS)
  find_package(GTest QUIET)
  photorig_require(GTest_FOUND "GoogleTest" "libgtest-dev libgmock-dev")
endif()
if(PHOTORIG_BUILD_BENCH)
  find_package(benchmark QUIET)
  photorig_require(benchmark_FOUND "Google Benchmark" "libbenchmark-dev")
endif()
