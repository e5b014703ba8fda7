# The V4L2 backend, run against the userspace V4L2 emulation (no kernel
# V4L2 or camera needed), and one test on real hardware.
iris_add_test(NAME v4l2_emulation_test SRCS v4l2_emulation_test.cc
  DEPS iris::v4l2_emulation TIMEOUT 60)
iris_add_test(NAME v4l2_backend_test SRCS v4l2_backend_test.cc
  DEPS iris::v4l2_emulation TIMEOUT 60)
iris_add_test(NAME v4l2_streaming_test SRCS v4l2_streaming_test.cc
  DEPS iris::v4l2_emulation TIMEOUT 60)
iris_add_test(NAME v4l2_controls_test SRCS v4l2_controls_test.cc
  DEPS iris::v4l2_emulation TIMEOUT 60)
iris_add_test(NAME v4l2_calibration_test SRCS v4l2_calibration_test.cc
  DEPS iris::v4l2_emulation iris::sim iris::calib iris::opencv TIMEOUT 120)
iris_add_test(NAME v4l2_hardware_test SRCS v4l2_hardware_test.cc DEPS iris::v4l2
  LABELS hardware)
