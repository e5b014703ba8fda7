# What irisd needs beside its binary (component irisd): the config, the
# systemd unit and the udev rule. The unit and the config follow the prefix
# given at install time: the .deb (prefix /usr) gets /etc/iris/irisd.yaml and
# the unit as written, `cmake --install build --prefix DIR` keeps all under DIR.
install(FILES udev/99-iris-cameras.rules DESTINATION lib/udev/rules.d COMPONENT irisd)
configure_file(install_irisd_files.cmake.in install_irisd_files.cmake @ONLY)
install(SCRIPT ${CMAKE_CURRENT_BINARY_DIR}/install_irisd_files.cmake COMPONENT irisd)
install(FILES ${PROJECT_SOURCE_DIR}/README.md DESTINATION ${CMAKE_INSTALL_DATADIR}/doc/irisd
        COMPONENT irisd)
