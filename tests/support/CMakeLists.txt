# Helpers shared by the tests that run the binaries (no gRPC in here: the
# tests that need a channel make their own).
add_library(iris_test_support STATIC test_support.cc)
add_library(iris::test_support ALIAS iris_test_support)
target_include_directories(iris_test_support PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(iris_test_support PUBLIC GTest::gtest)
iris_apply_warnings(iris_test_support)
