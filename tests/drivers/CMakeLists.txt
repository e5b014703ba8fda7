# tests for drivers
iris_add_test(NAME frame_test SRCS frame_test.cc DEPS iris::drivers)
iris_add_test(NAME camera_uri_test SRCS camera_uri_test.cc DEPS iris::drivers)
iris_add_test(NAME camera_registry_test SRCS camera_registry_test.cc DEPS iris::drivers)
iris_add_test(NAME convert_test SRCS convert_test.cc DEPS iris::drivers iris::opencv)
iris_add_test(NAME grabber_test SRCS grabber_test.cc DEPS iris::drivers)
