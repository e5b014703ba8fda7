iris_add_test(NAME iris_cli_test SRCS iris_cli_test.cc
  DEPS iris::test_support iris::opencv nlohmann_json::nlohmann_json)
target_compile_definitions(iris_cli_test PRIVATE IRIS_CLI_PATH="$<TARGET_FILE:iris>")
add_dependencies(iris_cli_test iris)
iris_add_test(NAME iris_calibrate_test SRCS iris_calibrate_test.cc
  DEPS iris::test_support iris::calib iris::sim iris::opencv_aruco nlohmann_json::nlohmann_json
       ZLIB::ZLIB)
target_compile_definitions(iris_calibrate_test PRIVATE IRIS_CLI_PATH="$<TARGET_FILE:iris>")
add_dependencies(iris_calibrate_test iris)
iris_add_test(NAME iris_calibrate_rig_test SRCS iris_calibrate_rig_test.cc
  DEPS iris::test_support iris::sim iris::opencv nlohmann_json::nlohmann_json)
target_compile_definitions(iris_calibrate_rig_test PRIVATE IRIS_CLI_PATH="$<TARGET_FILE:iris>")
add_dependencies(iris_calibrate_rig_test iris)
iris_add_test(NAME rig_session_test SRCS rig_session_test.cc DEPS iris::session iris::sim)

# irisd: CameraService in process, the binary (token, TLS, health), the gRPC
# subcommands of the CLI, and a Python client.
iris_add_test(NAME camera_service_test SRCS camera_service_test.cc
  DEPS iris::server iris::camera_backends iris::sim iris::test_support iris::opencv fmt::fmt
  TIMEOUT 120)
# The encoding the streams of a camera share (a private class of irisd).
iris_add_test(NAME encoded_frames_test SRCS encoded_frames_test.cc DEPS iris::server)
target_include_directories(encoded_frames_test PRIVATE ${PROJECT_SOURCE_DIR}/service/server)
iris_add_test(NAME daemon_config_test SRCS daemon_config_test.cc
  DEPS iris::server iris::test_support)
iris_add_test(NAME irisd_test SRCS irisd_test.cc
  DEPS iris::test_support iris::client iris::proto gRPC::grpc++ iris::opencv fmt::fmt
  TIMEOUT 120)
target_compile_definitions(irisd_test PRIVATE IRISD_PATH="$<TARGET_FILE:irisd>"
                                              IRIS_CLI_PATH="$<TARGET_FILE:iris>")
add_dependencies(irisd_test irisd iris)

# Debian's python3-grpcio is installed for the system interpreter, which
# need not be the first python3 on PATH.
set(IRIS_TEST_PYTHON /usr/bin/python3 CACHE FILEPATH "python3 with the grpc module, for tests")
if(IRIS_PYTHON_STUBS_DIR AND EXISTS ${IRIS_TEST_PYTHON})
  add_test(NAME irisd_python_stream_test
    COMMAND ${IRIS_TEST_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/python/stream_test.py
            $<TARGET_FILE:irisd>)
  set_tests_properties(irisd_python_stream_test PROPERTIES
    ENVIRONMENT "PYTHONPATH=${IRIS_PYTHON_STUBS_DIR};PYTHONDONTWRITEBYTECODE=1" TIMEOUT 60)
endif()

# The calibration store and sessions (no server), then CalibrationService and
# IntrinsicsService end to end through the irisd binary, in C++ and Python.
iris_add_test(NAME calibration_store_test SRCS calibration_store_test.cc
  DEPS iris::test_support iris::store fmt::fmt TIMEOUT 120)
# 32 s in a release build; 407-481 s under ASan (its timeout is 4x this one).
iris_add_test(NAME calibration_session_test SRCS calibration_session_test.cc
  DEPS iris::test_support iris::session iris::sim iris::opencv ZLIB::ZLIB fmt::fmt TIMEOUT 240)
iris_add_test(NAME calibration_e2e_test SRCS calibration_e2e_test.cc
  DEPS iris::test_support iris::proto gRPC::grpc++ iris::opencv fmt::fmt TIMEOUT 120)
target_compile_definitions(calibration_e2e_test PRIVATE IRISD_PATH="$<TARGET_FILE:irisd>"
                                                        IRIS_CLI_PATH="$<TARGET_FILE:iris>"
                                                        IRIS_TEST_TIME_SCALE=${IRIS_TEST_TIME_SCALE})
add_dependencies(calibration_e2e_test irisd iris)
if(IRIS_PYTHON_STUBS_DIR AND EXISTS ${IRIS_TEST_PYTHON})
  add_test(NAME irisd_python_calibrate_test
    COMMAND ${IRIS_TEST_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/python/calibrate_test.py
            $<TARGET_FILE:irisd>)
  set_tests_properties(irisd_python_calibrate_test PROPERTIES
    ENVIRONMENT "PYTHONPATH=${IRIS_PYTHON_STUBS_DIR};PYTHONDONTWRITEBYTECODE=1;IRIS_TEST_TIME_SCALE=${IRIS_TEST_TIME_SCALE}"
    TIMEOUT 90)
  if(IRIS_SANITIZE)
    set_tests_properties(irisd_python_calibrate_test PROPERTIES TIMEOUT 360)
  endif()
endif()

# kill -9 while committing: store_commit_loop commits in a loop, the test
# kills it at random moments and checks what survives.
iris_add_executable(NAME store_commit_loop SRCS store_commit_loop.cc DEPS iris::store)
iris_add_test(NAME store_kill_test SRCS store_kill_test.cc DEPS iris::test_support iris::store
  TIMEOUT 120)
target_compile_definitions(store_kill_test PRIVATE
  STORE_COMMIT_LOOP_PATH="$<TARGET_FILE:store_commit_loop>")
add_dependencies(store_kill_test store_commit_loop)

# Empty, huge, NUL-containing and path-traversing ids and serials in every
# RPC of the irisd binary; nothing may be written outside --store.
iris_add_test(NAME hostile_ids_test SRCS hostile_ids_test.cc
  DEPS iris::test_support iris::proto iris::store gRPC::grpc++ fmt::fmt TIMEOUT 120)
target_compile_definitions(hostile_ids_test PRIVATE IRISD_PATH="$<TARGET_FILE:irisd>")
add_dependencies(hostile_ids_test irisd)

# Commit over gRPC on a store whose disk is full or failing.
iris_add_test(NAME commit_faults_test SRCS commit_faults_test.cc
  DEPS iris::server iris::camera_backends iris::test_support fmt::fmt TIMEOUT 60)
# Session leases and take-over: in process on a manual clock, then a killed
# CLI through the binaries.
iris_add_test(NAME session_lease_test SRCS session_lease_test.cc
  DEPS iris::server iris::camera_backends iris::test_support iris::proto gRPC::grpc++ fmt::fmt
  TIMEOUT 120)
target_compile_definitions(session_lease_test PRIVATE IRISD_PATH="$<TARGET_FILE:irisd>"
                                                      IRIS_CLI_PATH="$<TARGET_FILE:iris>")
add_dependencies(session_lease_test irisd iris)

# irisd under hostile load: the token checked before a request is read,
# per-method request sizes, memory under 64 hostile clients.
iris_add_test(NAME irisd_limits_test SRCS irisd_limits_test.cc
  DEPS iris::test_support iris::proto gRPC::grpc++ fmt::fmt TIMEOUT 120)
target_compile_definitions(irisd_limits_test PRIVATE IRISD_PATH="$<TARGET_FILE:irisd>"
                                                     IRIS_CLI_PATH="$<TARGET_FILE:iris>")
add_dependencies(irisd_limits_test irisd iris)
# Protobuf's log lines: the limiter, and irisd under requests protobuf refuses.
iris_add_test(NAME protobuf_log_test SRCS protobuf_log_test.cc
  DEPS iris::server iris::test_support gRPC::grpc++ fmt::fmt TIMEOUT 120)
target_include_directories(protobuf_log_test PRIVATE ${PROJECT_SOURCE_DIR}/service/server)
target_compile_definitions(protobuf_log_test PRIVATE IRISD_PATH="$<TARGET_FILE:irisd>")
add_dependencies(protobuf_log_test irisd)

# irisd under a Type=notify unit: READY=1, watchdog pings, STOPPING=1.
iris_add_test(NAME systemd_notify_test SRCS systemd_notify_test.cc
  DEPS iris::test_support TIMEOUT 60)
target_compile_definitions(systemd_notify_test PRIVATE IRISD_PATH="$<TARGET_FILE:irisd>")
add_dependencies(systemd_notify_test irisd)

# irisd --metrics (a scrape over HTTP, counters moving with frames and calls)
# and --log-format json, through the binary.
iris_add_test(NAME irisd_metrics_test SRCS irisd_metrics_test.cc
  DEPS iris::test_support iris::proto gRPC::grpc++ nlohmann_json::nlohmann_json fmt::fmt
  TIMEOUT 120)
target_compile_definitions(irisd_metrics_test PRIVATE IRISD_PATH="$<TARGET_FILE:irisd>")
add_dependencies(irisd_metrics_test irisd)
