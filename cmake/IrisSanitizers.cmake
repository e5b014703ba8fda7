# Sanitizer and fuzzing builds (scripts/test.sh --sanitize, scripts/fuzz.sh).
#   -DIRIS_SANITIZE=address  ASan + UBSan; any report aborts the process.
#   -DIRIS_SANITIZE=thread   TSan.
#   -DIRIS_FUZZ=ON           libFuzzer targets in fuzz/ (clang only). Every
#                            library gets the fuzzer's coverage instrumentation
#                            (-fsanitize=fuzzer-no-link), so one ASan build
#                            serves the tests and the fuzzers.
# The flags apply to every target of the build, tests included; Debian's
# libraries (OpenCV, Ceres, gRPC, libstdc++) stay uninstrumented.
include_guard(GLOBAL)

set(IRIS_SANITIZE "" CACHE STRING "Sanitizers for every target: address (ASan+UBSan) or thread")
set_property(CACHE IRIS_SANITIZE PROPERTY STRINGS "" address thread)
option(IRIS_FUZZ "Build the libFuzzer targets in fuzz/ (clang)" OFF)

if(IRIS_SANITIZE STREQUAL "address")
  # vptr needs RTTI across libraries, which Debian's have; no recovery, so a
  # report fails the test that made it.
  set(iris_sanitize_flags -fsanitize=address,undefined -fno-sanitize-recover=all
                          -fno-omit-frame-pointer)
elseif(IRIS_SANITIZE STREQUAL "thread")
  set(iris_sanitize_flags -fsanitize=thread -fno-omit-frame-pointer)
elseif(NOT IRIS_SANITIZE STREQUAL "")
  message(FATAL_ERROR "IRIS_SANITIZE is '${IRIS_SANITIZE}'; expected address, thread or empty")
endif()
if(iris_sanitize_flags)
  add_compile_options(${iris_sanitize_flags})
  add_link_options(${iris_sanitize_flags})
endif()
# How many times slower than the release build the tests may find this one:
# tests of live sessions hold each simulated view this much longer, so that a
# detector 2-15x slower still sees the board held still.
if(IRIS_SANITIZE)
  set(IRIS_TEST_TIME_SCALE 8)
else()
  set(IRIS_TEST_TIME_SCALE 1)
endif()

if(IRIS_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "IRIS_FUZZ needs clang (libFuzzer); configure with "
                        "-DCMAKE_C_COMPILER=clang-14 -DCMAKE_CXX_COMPILER=clang++-14")
  endif()
  if(NOT IRIS_SANITIZE STREQUAL "address")
    message(FATAL_ERROR "IRIS_FUZZ runs the targets under ASan+UBSan: add -DIRIS_SANITIZE=address")
  endif()
  add_compile_options(-fsanitize=fuzzer-no-link)
endif()

# iris_add_fuzzer(NAME foo_fuzzer SRCS foo_fuzzer.cc DEPS ...)
# A libFuzzer binary; its seed corpus is fuzz/corpus/<NAME>/ (scripts/fuzz.sh).
function(iris_add_fuzzer)
  cmake_parse_arguments(ARG "" "NAME" "SRCS;DEPS" ${ARGN})
  add_executable(${ARG_NAME} ${ARG_SRCS})
  target_link_libraries(${ARG_NAME} PRIVATE ${ARG_DEPS})
  target_link_options(${ARG_NAME} PRIVATE -fsanitize=fuzzer)
  iris_apply_warnings(${ARG_NAME})
endfunction()
