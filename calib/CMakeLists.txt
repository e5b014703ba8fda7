# Calibration: closed-form initialisation (homographies, Zhang, DLT) and the
# Ceres refinement under solve/; target detection under detect/. Ceres stays out of the public headers.
iris_add_library(NAME iris_calib ALIAS iris::calib
  SRCS solve/homography.cc solve/zhang.cc solve/projection_matrix.cc solve/calibrate.cc
       solve/calibrate_rig.cc solve/stereo.cc
       detect/detect.cc detect/checkerboard.cc detect/saddle_refine.cc
  PUBLIC_DEPS iris::geometry Eigen3::Eigen absl::status absl::statusor
  PRIVATE_DEPS Ceres::ceres fmt::fmt iris::opencv)

# Quality checks and exports (calib/quality/, calib/export/).
target_sources(iris_calib PRIVATE
  quality/quality.cc quality/region.cc quality/model_choice.cc
  export/record.cc export/rig_export.cc export/opencv_yaml.cc export/ros_yaml.cc export/json.cc export/atomic_file.cc)
target_link_libraries(iris_calib PRIVATE nlohmann_json::nlohmann_json)

# Undistortion by precomputed fixed-point maps (calib/undistort/).
target_sources(iris_calib PRIVATE undistort/undistort.cc undistort/remap_kernels.cc)
target_link_libraries(iris_calib PUBLIC iris::drivers)

# Target detection beyond the checkerboard core: blur measure, AprilTag grids,
# ChArUco boards (OpenCV's aruco module finds their markers).
target_sources(iris_calib PRIVATE
  detect/sharpness.cc detect/apriltag.cc detect/aprilgrid.cc detect/tag_recovery.cc
  detect/edge_fit.cc detect/charuco.cc)
target_link_libraries(iris_calib PRIVATE PkgConfig::APRILTAG iris::opencv_aruco)

# Views in, calibration out (pipeline/), and the rules for a good view
# (select/) that live sessions apply and `iris calibrate` warns by.
target_sources(iris_calib PRIVATE pipeline/calibrate_views.cc select/view_selector.cc)
