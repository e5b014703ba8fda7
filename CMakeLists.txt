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

find_package(PkgConfig REQUIRED)
find_package(absl REQUIRED)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc imgcodecs calib3d)
find_package(yaml-cpp REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(fmt REQUIRED)
find_package(Ceres REQUIRED)
find_package(CLI11 CONFIG QUIET)
pkg_check_modules(APRILTAG REQUIRED IMPORTED_TARGET apriltag)
find_package(Protobuf REQUIRED)
find_package(gRPC CONFIG REQUIRED)
# irisd --metrics (service/server/metrics.h) and its benchmark.
find_package(prometheus-cpp CONFIG REQUIRED)
# Image decoding with the header read first (image/).
find_package(JPEG REQUIRED)
find_package(PNG REQUIRED)

# OpenCV's CMake config exports plain library names; wrap them once.
add_library(iris_opencv INTERFACE)
target_include_directories(iris_opencv SYSTEM INTERFACE ${OpenCV_INCLUDE_DIRS})
target_link_libraries(iris_opencv INTERFACE ${OpenCV_LIBS})
add_library(iris::opencv ALIAS iris_opencv)
# ChArUco markers: opencv_contrib's aruco module (Debian: libopencv-contrib-dev),
# only for the targets that read or draw markers.
find_package(OpenCV 4 REQUIRED COMPONENTS aruco)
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
