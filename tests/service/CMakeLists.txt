iris_add_test(NAME iris_cli_test SRCS iris_cli_test.cc
  DEPS iris::opencv nlohmann_json::nlohmann_json)
target_compile_definitions(iris_cli_test PRIVATE IRIS_CLI_PATH="$<TARGET_FILE:iris>")
add_dependencies(iris_cli_test iris)
