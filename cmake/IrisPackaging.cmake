# The .deb packages, one per install component, built in the build folder by
#   cpack -G DEB        (or: cmake --build build --target package)
#   irisd         the daemon, its config (a conffile), systemd unit, udev rule
#   iris          the command-line tool
#   iris-dev      headers, static libraries, the CMake package config
#   python3-iris  the Python client stubs
# dpkg-shlibdeps derives the runtime Depends of irisd and iris from their
# binaries, so they name libraries (libopencv-core406, ...), never -dev packages.
include_guard(GLOBAL)

set(CPACK_GENERATOR DEB)
set(CPACK_PACKAGE_NAME iris)
set(CPACK_PACKAGE_VENDOR "Iris developers")
set(CPACK_PACKAGE_CONTACT "Iris developers <dev@iris.invalid>")
set(CPACK_PACKAGE_DESCRIPTION_SUMMARY "Camera acquisition and calibration service")
set(CPACK_STRIP_FILES ON)  # RelWithDebInfo: the debug info stays in the build
set(CPACK_DEB_COMPONENT_INSTALL ON)
set(CPACK_COMPONENTS_ALL irisd iris dev python)
set(CPACK_DEBIAN_FILE_NAME DEB-DEFAULT)  # irisd_0.1.0-1_amd64.deb
set(CPACK_DEBIAN_PACKAGE_RELEASE 1)
set(CPACK_DEBIAN_PACKAGE_SECTION video)
set(CPACK_DEBIAN_PACKAGE_SHLIBDEPS ON)
set(CPACK_DEBIAN_COMPRESSION_TYPE xz)

set(CPACK_DEBIAN_IRISD_PACKAGE_NAME irisd)
set(CPACK_COMPONENT_IRISD_DESCRIPTION
    "Iris daemon: cameras and calibration over gRPC\n"
    "irisd serves the V4L2, GigE/USB3 Vision and libcamera cameras of this host, "
    "and calibrates them, as a systemd service (Type=notify, watchdog).")
# adduser: postinst creates the user `iris` the unit runs as.
set(CPACK_DEBIAN_IRISD_PACKAGE_DEPENDS adduser)
set(iris_debian_dir ${PROJECT_SOURCE_DIR}/deploy/debian)
set(CPACK_DEBIAN_IRISD_PACKAGE_CONTROL_EXTRA
    ${iris_debian_dir}/conffiles ${iris_debian_dir}/postinst ${iris_debian_dir}/prerm
    ${iris_debian_dir}/postrm)
set(CPACK_DEBIAN_IRISD_PACKAGE_CONTROL_STRICT_PERMISSION ON)

set(CPACK_DEBIAN_IRIS_PACKAGE_NAME iris)
set(CPACK_COMPONENT_IRIS_DESCRIPTION
    "Iris command-line tool\n"
    "iris lists and grabs from cameras, calibrates from images or a live camera, "
    "and talks to irisd.")

set(CPACK_DEBIAN_DEV_PACKAGE_NAME iris-dev)
set(CPACK_COMPONENT_DEV_DESCRIPTION
    "Iris libraries: headers, static libraries, CMake package config\n"
    "find_package(Iris) gives the iris:: targets (geometry, calib, drivers, server, ...).")
# What IrisConfig.cmake looks up (the libraries are static).
set(iris_dev_depends
    cmake pkg-config libabsl-dev libeigen3-dev libprotobuf-dev libgrpc++-dev libopencv-dev
    libopencv-contrib-dev libyaml-cpp-dev nlohmann-json3-dev libfmt-dev libceres-dev libcli11-dev
    libssl-dev libjpeg62-turbo-dev libpng-dev libapriltag-dev)
if(IRIS_WITH_ARAVIS)
  list(APPEND iris_dev_depends libaravis-dev)
endif()
if(IRIS_WITH_LIBCAMERA)
  list(APPEND iris_dev_depends libcamera-dev)
endif()
list(JOIN iris_dev_depends ", " CPACK_DEBIAN_DEV_PACKAGE_DEPENDS)

set(CPACK_DEBIAN_PYTHON_PACKAGE_NAME python3-iris)
set(CPACK_DEBIAN_PYTHON_PACKAGE_ARCHITECTURE all)
set(CPACK_DEBIAN_PYTHON_PACKAGE_SECTION python)
set(CPACK_DEBIAN_PYTHON_PACKAGE_DEPENDS "python3, python3-grpcio, python3-protobuf")
set(CPACK_COMPONENT_PYTHON_DESCRIPTION
    "Iris Python client stubs\n"
    "The iris.v1 gRPC stubs (import iris.v1.camera_pb2_grpc) for clients of irisd.")

include(CPack)
