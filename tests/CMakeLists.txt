add_subdirectory(support)
add_subdirectory(geometry)
add_subdirectory(image)
add_subdirectory(drivers)
add_subdirectory(sim)
add_subdirectory(backends)
add_subdirectory(calib)
add_subdirectory(service)
# Installing and packaging test the release build: a sanitized build's
# libraries cannot be linked by a project built without the sanitizers.
if(NOT IRIS_SANITIZE)
  add_subdirectory(deploy)
endif()

# Every tracked C++ file is clang-formatted with the repo's .clang-format.
find_program(CLANG_FORMAT clang-format)
if(CLANG_FORMAT)
  add_test(NAME clang_format_check
    COMMAND bash -c "git ls-files '*.cc' '*.h' | xargs -r ${CLANG_FORMAT} --dry-run -Werror"
    WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
endif()
