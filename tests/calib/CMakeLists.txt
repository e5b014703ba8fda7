iris_add_test(NAME homography_test SRCS homography_test.cc DEPS iris::calib)
iris_add_test(NAME zhang_test SRCS zhang_test.cc synthetic_views.cc DEPS iris::calib)
iris_add_test(NAME projection_matrix_test SRCS projection_matrix_test.cc DEPS iris::calib)
iris_add_test(NAME calibrate_test SRCS calibrate_test.cc synthetic_views.cc
  DEPS iris::calib iris::opencv)
iris_add_test(NAME undistort_test SRCS undistort_test.cc DEPS iris::calib iris::opencv)
