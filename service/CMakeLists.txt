find_package(CLI11 REQUIRED)
find_package(OpenSSL REQUIRED)

# The gRPC server, as a library so that tests and tools can start it in
# process; irisd is its main.
iris_add_library(NAME iris_server ALIAS iris::server
  SRCS server/server.cc server/auth.cc server/camera_manager.cc server/camera_service.cc
       server/proto_convert.cc
  INCLUDE_DIR ${CMAKE_CURRENT_SOURCE_DIR}/server
  PUBLIC_DEPS iris::proto iris::drivers gRPC::grpc++ gRPC::grpc++_reflection
  PRIVATE_DEPS fmt::fmt OpenSSL::Crypto)

iris_add_executable(NAME irisd
  SRCS server/irisd_main.cc
  DEPS iris::server iris::camera_backends CLI11::CLI11 yaml-cpp fmt::fmt)

iris_add_executable(NAME iris
  SRCS cli/iris_main.cc cli/grab_command.cc cli/list_command.cc
  DEPS iris::camera_backends iris::sim iris::drivers iris::opencv CLI11::CLI11
       nlohmann_json::nlohmann_json fmt::fmt)

install(TARGETS irisd iris RUNTIME DESTINATION bin)
