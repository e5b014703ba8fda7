find_package(CLI11 REQUIRED)
iris_add_executable(NAME iris
  SRCS cli/iris_main.cc cli/grab_command.cc cli/list_command.cc
  DEPS iris::camera_backends iris::sim iris::drivers iris::opencv CLI11::CLI11
       nlohmann_json::nlohmann_json fmt::fmt)
