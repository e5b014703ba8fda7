# tests for drivers
iris_add_test(NAME clock_test SRCS clock_test.cc DEPS iris::drivers iris::test_support)
iris_add_test(NAME frame_test SRCS frame_test.cc DEPS iris::drivers)
iris_add_test(NAME camera_uri_test SRCS camera_uri_test.cc DEPS iris::drivers)
iris_add_test(NAME camera_registry_test SRCS camera_registry_test.cc DEPS iris::drivers)
iris_add_test(NAME convert_test SRCS convert_test.cc DEPS iris::drivers iris::opencv)
iris_add_test(NAME worker_pool_test SRCS worker_pool_test.cc DEPS iris::drivers)
iris_add_test(NAME grabber_test SRCS grabber_test.cc DEPS iris::drivers iris::test_support fmt::fmt)
iris_add_test(NAME frame_set_test SRCS frame_set_test.cc DEPS iris::drivers iris::sim)

if(IRIS_WITH_ARAVIS)
  iris_add_test(NAME aravis_frame_ids_test SRCS aravis_frame_ids_test.cc DEPS iris::aravis)
  iris_add_test(NAME aravis_pixel_formats_test SRCS aravis_pixel_formats_test.cc DEPS iris::aravis)
  # Discovery reaches every fake on the host, and a GigE Vision fake binds
  # 127.0.0.1:3956: these run one at a time.
  iris_add_test(NAME aravis_fake_test SRCS aravis_fake_test.cc DEPS iris::aravis TIMEOUT 120)
  iris_add_test(NAME aravis_gv_test SRCS aravis_gv_test.cc DEPS iris::aravis iris::aravis_fake
    TIMEOUT 120)
  iris_add_test(NAME aravis_gv_recovery_test SRCS aravis_gv_recovery_test.cc
    DEPS iris::test_support iris::aravis iris::aravis_fake TIMEOUT 120)
  iris_add_test(NAME aravis_gv_calibration_test SRCS aravis_gv_calibration_test.cc
    DEPS iris::aravis iris::aravis_fake iris::sim iris::calib iris::opencv TIMEOUT 120)
  # The 1% packet loss run for a minute (the normal suite runs it for 10 s).
  add_test(NAME aravis_gv_packet_loss_long
    COMMAND aravis_gv_test --gtest_filter=*OnePercentPacketLoss*)
  set_tests_properties(aravis_gv_packet_loss_long PROPERTIES LABELS long TIMEOUT 180
    ENVIRONMENT IRIS_PACKET_LOSS_SECONDS=60)
  set_tests_properties(aravis_fake_test aravis_gv_test aravis_gv_recovery_test
    aravis_gv_calibration_test aravis_gv_packet_loss_long PROPERTIES RESOURCE_LOCK aravis_loopback)
endif()

if(IRIS_WITH_V4L2)
  add_subdirectory(v4l2)
endif()

if(IRIS_WITH_LIBCAMERA)
  iris_add_test(NAME libcamera_formats_test SRCS libcamera_formats_test.cc
    DEPS iris::libcamera PkgConfig::LIBCAMERA)
  iris_add_test(NAME libcamera_enumeration_test SRCS libcamera_enumeration_test.cc
    DEPS iris::libcamera)
  iris_add_test(NAME libcamera_camera_test SRCS libcamera_camera_test.cc DEPS iris::libcamera
    LABELS hardware)
endif()
