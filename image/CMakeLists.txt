# PNG and JPEG to grey, size checked from the library's own header read
# before decoding: uploads (sessions), image folders (the CLI) and
# MJPEG frames (drivers/) alike.
iris_add_library(NAME iris_image ALIAS iris::image
  SRCS decode.cc
  INCLUDE_DIR ${CMAKE_CURRENT_SOURCE_DIR}/include
  PUBLIC_DEPS absl::status absl::statusor
  PRIVATE_DEPS fmt::fmt JPEG::JPEG PNG::PNG)
