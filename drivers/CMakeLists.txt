# The frame-grabber abstraction.
iris_add_library(NAME iris_drivers ALIAS iris::drivers
  SRCS clock.cc frame.cc frame_source.cc camera_uri.cc camera_registry.cc frame_queue.cc grabber.cc
    convert.cc worker_pool.cc frame_set.cc
  PUBLIC_DEPS absl::status absl::statusor absl::time
  PRIVATE_DEPS fmt::fmt iris::image iris::opencv)

# The hardware backends, one target each; backends/ lists them.
if(IRIS_WITH_V4L2)
  add_subdirectory(v4l2)
endif()

if(IRIS_WITH_ARAVIS)
  add_subdirectory(aravis)
endif()

if(IRIS_WITH_LIBCAMERA)
  add_subdirectory(libcamera)
endif()
