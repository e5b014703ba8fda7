# A project outside Iris that links the installed libraries
# (find_package_test.sh builds it against a `cmake --install` prefix).
cmake_minimum_required(VERSION 3.25)
project(iris_consumer LANGUAGES CXX)

find_package(Iris REQUIRED)
add_executable(consumer main.cc)
target_link_libraries(consumer PRIVATE iris::geometry)
