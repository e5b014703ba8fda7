# The calibration store (service/store/) and live calibration sessions
# (service/session/): no gRPC in either, so they are tested without a server.
iris_add_library(NAME iris_store ALIAS iris::store
  SRCS store/calibration_store.cc
  INCLUDE_DIR ${CMAKE_CURRENT_SOURCE_DIR}/store/include
  PUBLIC_DEPS iris::calib Eigen3::Eigen absl::status absl::statusor
  PRIVATE_DEPS fmt::fmt nlohmann_json::nlohmann_json OpenSSL::Crypto)
iris_add_library(NAME iris_session ALIAS iris::session
  SRCS session/calibration_session.cc session/camera_feed.cc session/rig_session.cc
  INCLUDE_DIR ${CMAKE_CURRENT_SOURCE_DIR}/session/include
  PUBLIC_DEPS iris::store iris::calib iris::drivers iris::image absl::time
  PRIVATE_DEPS fmt::fmt)

# The gRPC server, as a library so that tests and tools can start it in
# process; irisd is its main. Its public headers are the server, the cameras
# and the services (server/include/iris/server/); the rest of server/ is
# private.
iris_add_library(NAME iris_server ALIAS iris::server
  SRCS server/server.cc server/auth.cc server/status.cc server/camera_manager.cc server/camera_service.cc
       server/proto_convert.cc
  INCLUDE_DIR ${CMAKE_CURRENT_SOURCE_DIR}/server/include
  PUBLIC_DEPS iris::proto iris::drivers gRPC::grpc++ gRPC::grpc++_reflection
  PRIVATE_DEPS fmt::fmt OpenSSL::Crypto)
# Frames (GrabFrame, StreamFrames): encoding shared by the streams that ask
# for the same, shared undistortion feeds on the grabber side.
target_sources(iris_server PRIVATE
  server/encoded_frames.cc server/frame_encoding.cc server/frame_streams.cc server/stream_watchdog.cc
  server/undistorted_feed.cc)
target_link_libraries(iris_server PUBLIC iris::calib iris::geometry)
# Calibration sessions and the intrinsics store (CalibrationService,
# IntrinsicsService).
target_sources(iris_server PRIVATE
  server/calibration_service.cc server/intrinsics_service.cc server/calibration_convert.cc
  server/current_calibration.cc)
target_link_libraries(iris_server PUBLIC iris::store iris::session)

# Protobuf's log lines, rate-limited (one per bad request otherwise).
target_sources(iris_server PRIVATE server/protobuf_log.cc)

# --metrics: Prometheus metrics served over HTTP (metrics.h); stderr lines as
# text or JSON (log.h).
target_sources(iris_server PRIVATE server/metrics.cc server/log.cc)
target_link_libraries(iris_server PRIVATE prometheus-cpp::core PkgConfig::HTTPLIB
                                          nlohmann_json::nlohmann_json)

# irisd's settings: config file and command line merged (LoadDaemonConfig).
target_sources(iris_server PRIVATE server/daemon_config.cc)
target_link_libraries(iris_server PRIVATE yaml-cpp)

iris_add_executable(NAME irisd
  SRCS server/irisd_main.cc
  DEPS iris::server iris::camera_backends CLI11::CLI11 fmt::fmt)

# The channel to irisd that the CLI's gRPC subcommands and the tests of the
# binaries share: connection flags, bearer token, TLS, message limits.
iris_add_library(NAME iris_client ALIAS iris::client
  SRCS cli/client.cc
  INCLUDE_DIR ${CMAKE_CURRENT_SOURCE_DIR}/cli/include
  PUBLIC_DEPS gRPC::grpc++
  PRIVATE_DEPS CLI11::CLI11 fmt::fmt)

iris_add_executable(NAME iris
  SRCS cli/iris_main.cc cli/grab_command.cc cli/list_command.cc cli/calibrate_command.cc
       cli/image_files.cc cli/rectify_command.cc
  DEPS iris::camera_backends iris::sim iris::calib iris::drivers iris::image iris::opencv CLI11::CLI11
       nlohmann_json::nlohmann_json fmt::fmt glog::glog)

# Subcommands that talk to irisd over gRPC, through iris::client.
target_sources(iris PRIVATE cli/cameras_command.cc cli/stream_command.cc)
target_link_libraries(iris PRIVATE iris::client iris::proto gRPC::grpc++)
# `iris calibrate --camera` (a live session) and `iris intrinsics`.
target_sources(iris PRIVATE cli/live_calibrate.cc cli/intrinsics_command.cc)

# Type=notify and the watchdog of the systemd unit (systemd_notify.h).
target_sources(irisd PRIVATE server/systemd_notify.cc)
target_link_libraries(irisd PRIVATE PkgConfig::SYSTEMD)

# --version prints project(VERSION).
target_compile_definitions(irisd PRIVATE IRIS_VERSION="${PROJECT_VERSION}")
target_compile_definitions(iris PRIVATE IRIS_VERSION="${PROJECT_VERSION}")

install(TARGETS irisd RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR} COMPONENT irisd)
install(TARGETS iris RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR} COMPONENT iris)
