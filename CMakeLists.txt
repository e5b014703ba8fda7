cmake_minimum_required(VERSION 3.25)
project(iris VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE RelWithDebInfo)
endif()

list(APPEND CMAKE_MODULE_PATH ${PROJECT_SOURCE_DIR}/cmake)
include(IrisHelpers)
include(IrisSanitizers)

option(IRIS_WITH_V4L2 "Build the V4L2 backend" ON)
option(IRIS_WITH_ARAVIS "Build the Aravis (GigE/USB3 Vision) backend" ON)
option(IRIS_WITH_LIBCAMERA "Build the libcamera backend" ON)
option(IRIS_BUILD_TESTS "Build the tests" ON)
option(IRIS_BUILD_BENCH "Build the benchmarks" ON)

# Every dependency is looked up here, once; cmake/IrisConfig.cmake.in repeats
# the list for projects that link the installed libraries.
find_package(PkgConfig REQUIRED)
find_package(Threads REQUIRED)
find_package(absl REQUIRED)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
# aruco: ChArUco markers, from opencv_contrib (Debian: libopencv-contrib-dev).
find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc imgcodecs calib3d aruco)
find_package(yaml-cpp REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(fmt REQUIRED)
find_package(Ceres REQUIRED)
find_package(CLI11 CONFIG REQUIRED)
pkg_check_modules(APRILTAG REQUIRED IMPORTED_TARGET apriltag)
# sd_notify for irisd's systemd unit (Debian: libsystemd-dev).
pkg_check_modules(SYSTEMD REQUIRED IMPORTED_TARGET libsystemd)
find_package(Protobuf REQUIRED)
find_package(gRPC CONFIG REQUIRED)
find_package(OpenSSL REQUIRED)
# irisd --metrics (service/server/metrics.h) and its benchmark: the registry
# and text format from prometheus-cpp, HTTP from cpp-httplib.
find_package(prometheus-cpp CONFIG REQUIRED)
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)
# Image decoding with the header read first (image/).
find_package(JPEG REQUIRED)
find_package(PNG REQUIRED)

# OpenCV's CMake config exports plain library names; wrap them once. Markers
# (aruco) only for the targets that read or draw them.
add_library(iris_opencv INTERFACE)
target_include_directories(iris_opencv SYSTEM INTERFACE ${OpenCV_INCLUDE_DIRS})
target_link_libraries(iris_opencv INTERFACE opencv_core opencv_imgproc opencv_imgcodecs
                                            opencv_calib3d)
add_library(iris::opencv ALIAS iris_opencv)
add_library(iris_opencv_aruco INTERFACE)
target_link_libraries(iris_opencv_aruco INTERFACE iris_opencv opencv_aruco)
add_library(iris::opencv_aruco ALIAS iris_opencv_aruco)

add_subdirectory(geometry)
add_subdirectory(image)
add_subdirectory(drivers)
add_subdirectory(sim)
add_subdirectory(backends)  # the list of backends, above drivers/ and sim/
add_subdirectory(calib)
add_subdirectory(proto)
add_subdirectory(service)
add_subdirectory(deploy)  # config, systemd unit, udev rule
include(IrisInstall)      # headers, libraries, CMake package config
include(IrisPackaging)    # CPack: the .deb packages

if(IRIS_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  add_subdirectory(tests)
endif()

if(IRIS_FUZZ)
  add_subdirectory(fuzz)
endif()

if(IRIS_BUILD_BENCH)
  find_package(benchmark REQUIRED)
  add_subdirectory(bench)
endif()
