# Installing and packaging (cmake --install, cpack) and the systemd unit.
# `cmake --install` into a temporary prefix, and a project that builds
# against it with find_package(Iris).
add_test(NAME find_package_test
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/find_package_test.sh ${PROJECT_BINARY_DIR})
set_tests_properties(find_package_test PROPERTIES TIMEOUT 300)

# The .deb packages (cpack strips and compresses everything: over 30 s).
find_program(DPKG_DEB dpkg-deb)
if(DPKG_DEB)
  add_test(NAME package_test
    COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/package_test.sh ${PROJECT_BINARY_DIR} ${PROJECT_VERSION})
  set_tests_properties(package_test PROPERTIES LABELS long TIMEOUT 900)
endif()
# Both run the install, which writes the unit for its prefix in the build folder.
set_tests_properties(find_package_test PROPERTIES RESOURCE_LOCK iris_install)
if(DPKG_DEB)
  set_tests_properties(package_test PROPERTIES RESOURCE_LOCK iris_install)
endif()

# systemd-analyze's exposure score of the unit (0-100 here; the README gives
# it /10): a loosened unit fails.
find_program(SYSTEMD_ANALYZE systemd-analyze)
if(SYSTEMD_ANALYZE)
  add_test(NAME systemd_unit_security_test
    COMMAND ${SYSTEMD_ANALYZE} security --offline=yes --threshold=20
            ${PROJECT_SOURCE_DIR}/deploy/systemd/irisd.service)
endif()
