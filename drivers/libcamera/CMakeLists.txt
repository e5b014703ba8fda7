# Cameras through libcamera (the "libcamera:" backend), built against 0.0.3;
# version-specific code lives in compat.cc. libcamera's headers stay out of
# the public headers and are SYSTEM includes (their warnings must not fail
# -Werror builds).
pkg_check_modules(LIBCAMERA QUIET IMPORTED_TARGET GLOBAL libcamera)
if(NOT LIBCAMERA_FOUND)
  message(FATAL_ERROR "IRIS_WITH_LIBCAMERA is ON but pkg-config finds no libcamera: install "
                      "libcamera-dev, or configure with -DIRIS_WITH_LIBCAMERA=OFF")
endif()
get_target_property(_iris_libcamera_includes PkgConfig::LIBCAMERA INTERFACE_INCLUDE_DIRECTORIES)
set_target_properties(PkgConfig::LIBCAMERA PROPERTIES
  INTERFACE_SYSTEM_INCLUDE_DIRECTORIES "${_iris_libcamera_includes}")

iris_add_library(NAME iris_libcamera ALIAS iris::libcamera
  SRCS libcamera_backend.cc libcamera_camera.cc libcamera_formats.cc camera_manager.cc compat.cc
  PUBLIC_DEPS iris::drivers absl::status absl::statusor
  PRIVATE_DEPS PkgConfig::LIBCAMERA fmt::fmt)
