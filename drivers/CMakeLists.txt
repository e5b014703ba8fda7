# The frame-grabber abstraction.
iris_add_library(NAME iris_drivers ALIAS iris::drivers
  SRCS frame.cc frame_source.cc camera_uri.cc camera_registry.cc grabber.cc convert.cc
  PUBLIC_DEPS absl::status absl::statusor absl::time
  PRIVATE_DEPS fmt::fmt iris::opencv)

# Every backend of this build, registered in one place (backends.cc).
iris_add_library(NAME iris_camera_backends ALIAS iris::camera_backends
  SRCS backends.cc
  PUBLIC_DEPS iris::drivers
  PRIVATE_DEPS iris::sim)
