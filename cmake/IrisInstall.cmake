# The libraries for other projects (component dev): iris_add_library installs
# each with its headers into the export set IrisTargets; here the set and
# OpenCV's wrappers are installed with a package config, so that
#   find_package(Iris REQUIRED)
#   target_link_libraries(app PRIVATE iris::calib)
# works against the installed prefix.
include_guard(GLOBAL)
include(CMakePackageConfigHelpers)

set_target_properties(iris_opencv PROPERTIES EXPORT_NAME opencv)
set_target_properties(iris_opencv_aruco PROPERTIES EXPORT_NAME opencv_aruco)
install(TARGETS iris_opencv iris_opencv_aruco EXPORT IrisTargets COMPONENT dev)

set(IRIS_INSTALL_CMAKEDIR ${CMAKE_INSTALL_LIBDIR}/cmake/Iris)
install(EXPORT IrisTargets NAMESPACE iris:: DESTINATION ${IRIS_INSTALL_CMAKEDIR} COMPONENT dev)
configure_package_config_file(${PROJECT_SOURCE_DIR}/cmake/IrisConfig.cmake.in
  ${PROJECT_BINARY_DIR}/IrisConfig.cmake INSTALL_DESTINATION ${IRIS_INSTALL_CMAKEDIR})
# 0.x: a new minor version may break the API.
write_basic_package_version_file(${PROJECT_BINARY_DIR}/IrisConfigVersion.cmake
  VERSION ${PROJECT_VERSION} COMPATIBILITY SameMinorVersion)
install(FILES ${PROJECT_BINARY_DIR}/IrisConfig.cmake ${PROJECT_BINARY_DIR}/IrisConfigVersion.cmake
        DESTINATION ${IRIS_INSTALL_CMAKEDIR} COMPONENT dev)

# cpack (CPACK_STRIP_FILES) and `cmake --install --strip` strip the programs,
# not static libraries: their debug info (over 300 MB) goes here.
install(CODE "
  if(CMAKE_INSTALL_DO_STRIP)
    file(GLOB iris_archives \"\$ENV{DESTDIR}\${CMAKE_INSTALL_PREFIX}/${CMAKE_INSTALL_LIBDIR}/libiris_*.a\")
    foreach(archive IN LISTS iris_archives)
      execute_process(COMMAND \"${CMAKE_STRIP}\" --strip-debug \"\${archive}\" COMMAND_ERROR_IS_FATAL ANY)
    endforeach()
  endif()" COMPONENT dev)
