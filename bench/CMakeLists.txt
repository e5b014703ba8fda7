# Benchmarks, each beside the baseline it beats. A quick "smoke" run of each
# is a CTest entry (label "bench") so they stay built and runnable; no speed
# is asserted there.

# What the detection and calibration benchmarks share (bench_support.h).
iris_add_library(NAME iris_bench_support SRCS bench_support.cc
  INCLUDE_DIR ${CMAKE_CURRENT_SOURCE_DIR} NO_INSTALL
  PUBLIC_DEPS iris::calib iris::sim iris::opencv
  PRIVATE_DEPS iris::drivers fmt::fmt)

# Calibration accuracy and speed beside OpenCV (plain executable, --quick).
iris_add_executable(NAME iris_calib_bench SRCS calib_bench.cc
  DEPS iris_bench_support iris::calib iris::sim iris::opencv fmt::fmt)
if(IRIS_BUILD_TESTS)
  add_test(NAME calib_bench_smoke COMMAND iris_calib_bench --quick)
  set_tests_properties(calib_bench_smoke PROPERTIES LABELS "bench" TIMEOUT 300)
endif()

# Rig (stereo) calibration beside OpenCV's stereoCalibrate and stereoRectify (--quick).
iris_add_executable(NAME iris_rig_bench SRCS rig_bench.cc
  DEPS iris_bench_support iris::calib iris::sim iris::opencv fmt::fmt)
if(IRIS_BUILD_TESTS)
  add_test(NAME rig_bench_smoke COMMAND iris_rig_bench --quick)
  set_tests_properties(rig_bench_smoke PROPERTIES LABELS "bench" TIMEOUT 300)
endif()

# Target detection accuracy and speed beside OpenCV's checkerboard detectors
# and the AprilTag library, on the same simulated images (--quick).
iris_add_executable(NAME iris_detect_bench SRCS detect_bench.cc
  DEPS iris_bench_support iris::calib iris::sim iris::opencv PkgConfig::APRILTAG fmt::fmt)
if(IRIS_BUILD_TESTS)
  add_test(NAME detect_bench_smoke COMMAND iris_detect_bench --quick)
  set_tests_properties(detect_bench_smoke PROPERTIES LABELS "bench" TIMEOUT 300)
endif()

# iris_add_bench(NAME foo_bench SRCS foo_bench.cc DEPS ...): a Google
# Benchmark executable and its smoke run (--benchmark_min_time=0.01).
function(iris_add_bench)
  cmake_parse_arguments(ARG "" "NAME" "SRCS;DEPS" ${ARGN})
  add_executable(${ARG_NAME} ${ARG_SRCS})
  target_link_libraries(${ARG_NAME} PRIVATE ${ARG_DEPS} benchmark::benchmark)
  iris_apply_warnings(${ARG_NAME})
  if(IRIS_BUILD_TESTS)
    add_test(NAME ${ARG_NAME}_smoke COMMAND ${ARG_NAME} --benchmark_min_time=0.01)
    set_tests_properties(${ARG_NAME}_smoke PROPERTIES LABELS "bench" TIMEOUT 300)
  endif()
endfunction()

iris_add_bench(NAME undistort_bench SRCS undistort_bench.cc DEPS iris::calib iris::opencv)

# End-to-end streaming through irisd's CameraService over loopback: frames/s
# and latency, raw and undistorted, 1 and 8 clients, and the server's memory
# while a client stalls (--stall_s, default 60). Its smoke run is short.
add_executable(streaming_bench streaming_bench.cc)
target_link_libraries(streaming_bench PRIVATE iris::server iris::camera_backends iris::sim
                                              benchmark::benchmark fmt::fmt)
iris_apply_warnings(streaming_bench)
if(IRIS_BUILD_TESTS)
  add_test(NAME streaming_bench_smoke COMMAND streaming_bench --duration_s=0.25 --stall_s=1.5)
  set_tests_properties(streaming_bench_smoke PROPERTIES LABELS "bench" TIMEOUT 120)
endif()

# Detection on the boards people bring (contrast, glare, uneven light, small
# boards, JPEG, colour, Bayer and 16-bit input, the other colouring, partial
# aprilgrids) beside OpenCV and the AprilTag library (--quick: one frame a row).
iris_add_executable(NAME iris_robustness_bench SRCS robustness_bench.cc
  DEPS iris_bench_support iris::calib iris::sim iris::drivers iris::opencv fmt::fmt)
if(IRIS_BUILD_TESTS)
  add_test(NAME robustness_bench_smoke COMMAND iris_robustness_bench --quick)
  set_tests_properties(robustness_bench_smoke PROPERTIES LABELS "bench" TIMEOUT 300)
endif()

# The simulated camera's time per 1280x960 frame: a full render beside the
# noise-free held view it serves again without rendering.
iris_add_bench(NAME sim_render_bench SRCS sim_render_bench.cc DEPS iris::sim fmt::fmt)

# GigE Vision frames/s over loopback from Aravis's fake, through the aravis:
# backend. Its smoke run binds 127.0.0.1:3956 like the aravis_* tests.
if(IRIS_WITH_ARAVIS)
  iris_add_bench(NAME aravis_loopback_bench SRCS aravis_loopback_bench.cc DEPS iris::aravis_fake)
  if(IRIS_BUILD_TESTS)
    set_tests_properties(aravis_loopback_bench_smoke PROPERTIES RESOURCE_LOCK aravis_loopback)
  endif()
endif()

# What irisd --metrics adds to each streamed frame (StreamMetrics, a private
# class of irisd) beside the copy and serialization of the frame it counts.
iris_add_bench(NAME metrics_bench SRCS metrics_bench.cc
  DEPS iris::server iris::proto prometheus-cpp::core)
target_include_directories(metrics_bench PRIVATE ${PROJECT_SOURCE_DIR}/service/server)
