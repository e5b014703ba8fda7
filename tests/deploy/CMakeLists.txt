# Installing and packaging (cmake --install, cpack) and the systemd unit.
# `cmake --install` into a temporary prefix, and a project that builds
# against it with find_package(Iris).
add_test(NAME find_package_test
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/find_package_test.sh ${PROJECT_BINARY_DIR})
set_tests_properties(find_package_test PROPERTIES TIMEOUT 300)

# systemd-analyze's exposure score of the unit (0-100 here; the README gives
# it /10): a loosened unit fails.
find_program(SYSTEMD_ANALYZE systemd-analyze)
if(SYSTEMD_ANALYZE)
  add_test(NAME systemd_unit_security_test
    COMMAND ${SYSTEMD_ANALYZE} security --offline=yes --threshold=20
            ${PROJECT_SOURCE_DIR}/deploy/systemd/irisd.service)
endif()
