# Uniform targets: every library gets the project's warnings, C++20 and its
# public headers under <folder>/include.
include_guard(GLOBAL)
include(GNUInstallDirs)

option(IRIS_WERROR "Treat warnings as errors" OFF)

function(iris_apply_warnings target)
  target_compile_options(${target} PRIVATE -Wall -Wextra -Wpedantic -Wshadow
                                           -Wnon-virtual-dtor -Wno-missing-field-initializers)
  if(IRIS_WERROR)
    target_compile_options(${target} PRIVATE -Werror)
  endif()
endfunction()

# iris_add_library(NAME iris_x ALIAS iris::x SRCS a.cc b.cc
#                  PUBLIC_DEPS ... PRIVATE_DEPS ... [INCLUDE_DIR dir] [NO_INSTALL])
# Installed (component dev) and exported as its ALIAS (IrisTargets, see
# IrisInstall.cmake), headers and all; NO_INSTALL for fakes and test helpers.
function(iris_add_library)
  cmake_parse_arguments(ARG "NO_INSTALL" "NAME;ALIAS;INCLUDE_DIR" "SRCS;PUBLIC_DEPS;PRIVATE_DEPS"
                        ${ARGN})
  add_library(${ARG_NAME} STATIC ${ARG_SRCS})
  if(ARG_ALIAS)
    add_library(${ARG_ALIAS} ALIAS ${ARG_NAME})
  endif()
  if(NOT ARG_INCLUDE_DIR)
    set(ARG_INCLUDE_DIR ${CMAKE_CURRENT_SOURCE_DIR}/include)
  endif()
  target_include_directories(${ARG_NAME} PUBLIC $<BUILD_INTERFACE:${ARG_INCLUDE_DIR}>
                                                $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
  target_link_libraries(${ARG_NAME} PUBLIC ${ARG_PUBLIC_DEPS} PRIVATE ${ARG_PRIVATE_DEPS})
  target_compile_features(${ARG_NAME} PUBLIC cxx_std_20)
  iris_apply_warnings(${ARG_NAME})
  if(NOT ARG_NO_INSTALL)
    if(NOT ARG_ALIAS MATCHES "^iris::")
      message(FATAL_ERROR "iris_add_library(${ARG_NAME}): an installed library needs ALIAS iris::...")
    endif()
    string(REPLACE "iris::" "" export_name ${ARG_ALIAS})
    set_target_properties(${ARG_NAME} PROPERTIES EXPORT_NAME ${export_name})
    install(TARGETS ${ARG_NAME} EXPORT IrisTargets
            ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR} COMPONENT dev)
    install(DIRECTORY ${ARG_INCLUDE_DIR}/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR} COMPONENT dev)
  endif()
endfunction()

# iris_add_executable(NAME iris SRCS main.cc DEPS ...)
function(iris_add_executable)
  cmake_parse_arguments(ARG "" "NAME" "SRCS;DEPS" ${ARGN})
  add_executable(${ARG_NAME} ${ARG_SRCS})
  target_link_libraries(${ARG_NAME} PRIVATE ${ARG_DEPS})
  iris_apply_warnings(${ARG_NAME})
endfunction()

# iris_add_test(NAME foo_test SRCS foo_test.cc DEPS ... [LABELS ...])
# Tests run from the project root; they find their data through IRIS_SOURCE_DIR.
function(iris_add_test)
  cmake_parse_arguments(ARG "" "NAME;TIMEOUT" "SRCS;DEPS;LABELS" ${ARGN})
  add_executable(${ARG_NAME} ${ARG_SRCS})
  target_link_libraries(${ARG_NAME} PRIVATE ${ARG_DEPS} GTest::gtest GTest::gmock GTest::gtest_main)
  iris_apply_warnings(${ARG_NAME})
  target_compile_definitions(${ARG_NAME} PRIVATE IRIS_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  add_test(NAME ${ARG_NAME} COMMAND ${ARG_NAME} WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
  if(NOT ARG_TIMEOUT)
    set(ARG_TIMEOUT 300)
  endif()
  # Sanitized code runs 2-15x slower: the same test, more time to finish.
  if(IRIS_SANITIZE)
    math(EXPR ARG_TIMEOUT "${ARG_TIMEOUT} * 4")
  endif()
  set_tests_properties(${ARG_NAME} PROPERTIES TIMEOUT ${ARG_TIMEOUT})
  if(ARG_LABELS)
    set_tests_properties(${ARG_NAME} PROPERTIES LABELS "${ARG_LABELS}")
  endif()
endfunction()
