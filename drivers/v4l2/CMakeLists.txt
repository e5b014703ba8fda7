# The V4L2 backend (scheme "v4l2") and, for tests and demos, a userspace
# emulation of a V4L2 capture device behind the same system-call seam.
include(CheckIncludeFileCXX)
check_include_file_cxx(linux/videodev2.h IRIS_HAVE_VIDEODEV2_H)
if(NOT IRIS_HAVE_VIDEODEV2_H)
  message(FATAL_ERROR "IRIS_WITH_V4L2 needs <linux/videodev2.h> (Debian: linux-libc-dev); "
                      "or configure with -DIRIS_WITH_V4L2=OFF")
endif()

iris_add_library(NAME iris_v4l2 ALIAS iris::v4l2
  SRCS kernel_syscalls.cc device.cc formats.cc v4l2_camera.cc v4l2_backend.cc focus.cc
  PUBLIC_DEPS iris::drivers
  PRIVATE_DEPS fmt::fmt Threads::Threads)

# Used by tests/drivers/v4l2; the adapter never links it.
iris_add_library(NAME iris_v4l2_emulation ALIAS iris::v4l2_emulation
  SRCS testing/emulated_v4l2.cc
  INCLUDE_DIR ${CMAKE_CURRENT_SOURCE_DIR}/testing/include NO_INSTALL
  PUBLIC_DEPS iris::v4l2
  PRIVATE_DEPS iris::sim fmt::fmt Threads::Threads)
