# GigE Vision and USB3 Vision cameras through Aravis 0.8 (the "aravis:" backend).
# Aravis and GLib headers stay out of the public headers; they are SYSTEM
# includes so that their warnings do not fail -Werror builds.
pkg_check_modules(ARAVIS QUIET IMPORTED_TARGET aravis-0.8)
if(NOT ARAVIS_FOUND)
  message(FATAL_ERROR "IRIS_WITH_ARAVIS is ON but pkg-config finds no aravis-0.8: install "
                      "libaravis-dev libusb-1.0-0-dev, or configure with -DIRIS_WITH_ARAVIS=OFF")
endif()
get_target_property(_iris_aravis_includes PkgConfig::ARAVIS INTERFACE_INCLUDE_DIRECTORIES)
set_target_properties(PkgConfig::ARAVIS PROPERTIES
  INTERFACE_SYSTEM_INCLUDE_DIRECTORIES "${_iris_aravis_includes}")

iris_add_library(NAME iris_aravis ALIAS iris::aravis
  SRCS aravis_backend.cc aravis_camera.cc errors.cc frame_ids.cc pixel_formats.cc
  PUBLIC_DEPS iris::drivers absl::status absl::statusor absl::time
  PRIVATE_DEPS PkgConfig::ARAVIS fmt::fmt)

# The GigE Vision fake on a local address (Aravis's fake camera behind Iris's
# own GVCP/GVSP, which resends), for tests and demos; the backend never links it.
iris_add_library(NAME iris_aravis_fake ALIAS iris::aravis_fake
  SRCS testing/fake_gv_camera.cc
  INCLUDE_DIR ${CMAKE_CURRENT_SOURCE_DIR}/testing/include NO_INSTALL
  PUBLIC_DEPS iris::aravis absl::statusor
  PRIVATE_DEPS PkgConfig::ARAVIS fmt::fmt)
