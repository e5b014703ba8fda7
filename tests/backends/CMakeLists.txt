# tests for the list of backends
iris_add_test(NAME backends_test SRCS backends_test.cc DEPS iris::camera_backends)

if(IRIS_WITH_V4L2)
  iris_add_test(NAME v4l2_registry_test SRCS v4l2_registry_test.cc DEPS iris::camera_backends)
endif()
