# The systemd unit.
# systemd-analyze's exposure score of the unit (0-100 here; the README gives
# it /10): a loosened unit fails.
find_program(SYSTEMD_ANALYZE systemd-analyze)
if(SYSTEMD_ANALYZE)
  add_test(NAME systemd_unit_security_test
    COMMAND ${SYSTEMD_ANALYZE} security --offline=yes --threshold=20
            ${PROJECT_SOURCE_DIR}/deploy/systemd/irisd.service)
endif()
