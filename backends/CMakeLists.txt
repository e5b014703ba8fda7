# Every backend of this build, registered in one place (backends.cc): the
# composition root above drivers/ and sim/, linked by the programs.
iris_add_library(NAME iris_camera_backends ALIAS iris::camera_backends
  SRCS backends.cc
  PUBLIC_DEPS iris::drivers
  PRIVATE_DEPS iris::sim)

if(IRIS_WITH_V4L2)
  target_link_libraries(iris_camera_backends PRIVATE iris::v4l2)
  target_compile_definitions(iris_camera_backends PRIVATE IRIS_HAVE_V4L2=1)
endif()

if(IRIS_WITH_ARAVIS)
  target_link_libraries(iris_camera_backends PRIVATE iris::aravis)
  target_compile_definitions(iris_camera_backends PRIVATE IRIS_HAVE_ARAVIS=1)
endif()

if(IRIS_WITH_LIBCAMERA)
  target_link_libraries(iris_camera_backends PRIVATE iris::libcamera)
  target_compile_definitions(iris_camera_backends PRIVATE IRIS_HAVE_LIBCAMERA=1)
endif()
