# The frame-grabber abstraction.
iris_add_library(NAME iris_drivers ALIAS iris::drivers
  SRCS clock.cc frame.cc frame_source.cc camera_uri.cc camera_registry.cc frame_queue.cc grabber.cc
    convert.cc
  PUBLIC_DEPS absl::status absl::statusor absl::time
  PRIVATE_DEPS fmt::fmt iris::opencv)

# Every backend of this build, registered in one place (backends.cc).
iris_add_library(NAME iris_camera_backends ALIAS iris::camera_backends
  SRCS backends.cc
  PUBLIC_DEPS iris::drivers
  PRIVATE_DEPS iris::sim)

if(IRIS_WITH_V4L2)
  add_subdirectory(v4l2)
  target_link_libraries(iris_camera_backends PRIVATE iris::v4l2)
  target_compile_definitions(iris_camera_backends PRIVATE IRIS_HAVE_V4L2=1)
endif()

if(IRIS_WITH_ARAVIS)
  add_subdirectory(aravis)
  target_link_libraries(iris_camera_backends PRIVATE iris::aravis)
  target_compile_definitions(iris_camera_backends PRIVATE IRIS_HAVE_ARAVIS=1)
endif()

if(IRIS_WITH_LIBCAMERA)
  add_subdirectory(libcamera)
  target_link_libraries(iris_camera_backends PRIVATE iris::libcamera)
  target_compile_definitions(iris_camera_backends PRIVATE IRIS_HAVE_LIBCAMERA=1)
endif()
