iris_add_test(NAME homography_test SRCS homography_test.cc DEPS iris::calib)
iris_add_test(NAME zhang_test SRCS zhang_test.cc synthetic_views.cc DEPS iris::calib)
iris_add_test(NAME projection_matrix_test SRCS projection_matrix_test.cc DEPS iris::calib)
iris_add_test(NAME calibrate_test SRCS calibrate_test.cc synthetic_views.cc
  DEPS iris::calib iris::opencv)
# The solver's cost function is private to calib/; its derivatives are
# checked here against Ceres's automatic and numeric ones.
iris_add_test(NAME reprojection_cost_test SRCS reprojection_cost_test.cc
  DEPS iris::geometry Ceres::ceres)
target_include_directories(reprojection_cost_test PRIVATE ${PROJECT_SOURCE_DIR}/calib/solve)
iris_add_test(NAME quality_test SRCS quality_test.cc synthetic_views.cc DEPS iris::calib)
iris_add_test(NAME calibrate_views_test SRCS calibrate_views_test.cc synthetic_views.cc
  DEPS iris::calib)
iris_add_test(NAME view_selector_test SRCS view_selector_test.cc synthetic_views.cc
  DEPS iris::calib)
iris_add_test(NAME export_test SRCS export_test.cc
  DEPS iris::test_support iris::calib iris::opencv yaml-cpp nlohmann_json::nlohmann_json)
iris_add_test(NAME undistort_test SRCS undistort_test.cc DEPS iris::calib iris::opencv)
iris_add_test(NAME checkerboard_detect_test SRCS checkerboard_detect_test.cc detect_test_support.cc
  DEPS iris::calib iris::sim iris::opencv fmt::fmt)
# pjpeg, the JPEG decoder of AprilTag's own detection test, so that its photos
# give the pixels it was recorded on. It comes with the library's headers
# (Debian: libapriltag-dev) but apriltag.pc does not list it.
find_library(APRILTAG_UTILS_LIBRARY apriltag-utils HINTS ${APRILTAG_LIBRARY_DIRS})
if(NOT APRILTAG_UTILS_LIBRARY)
  message(FATAL_ERROR "aprilgrid_detect_test needs libapriltag-utils (AprilTag's pjpeg JPEG "
    "decoder), which was not found; on Debian install libapriltag-dev "
    "(deploy/install-deps.sh), or set APRILTAG_UTILS_LIBRARY to its path")
endif()
iris_add_test(NAME aprilgrid_detect_test SRCS aprilgrid_detect_test.cc detect_test_support.cc
  DEPS iris::calib iris::sim iris::opencv ${APRILTAG_UTILS_LIBRARY} PkgConfig::APRILTAG fmt::fmt)
iris_add_test(NAME charuco_detect_test SRCS charuco_detect_test.cc detect_test_support.cc
  DEPS iris::calib iris::sim iris::opencv_aruco fmt::fmt)
# One test per variation of bench/robustness_bench.cc, beside OpenCV's detectors.
iris_add_test(NAME detect_robustness_test SRCS detect_robustness_test.cc detect_test_support.cc
  DEPS iris::calib iris::sim iris::drivers iris::opencv fmt::fmt)
iris_add_test(NAME calibrate_rig_test SRCS calibrate_rig_test.cc synthetic_views.cc
  DEPS iris::calib)
