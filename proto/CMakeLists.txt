# Generated protobuf and gRPC code for the iris.v1 API: its own library, so
# that only service/ sees gRPC headers.
set(IRIS_PROTO_FILES
  ${CMAKE_CURRENT_SOURCE_DIR}/iris/v1/common.proto
  ${CMAKE_CURRENT_SOURCE_DIR}/iris/v1/camera.proto
  ${CMAKE_CURRENT_SOURCE_DIR}/iris/v1/calibration.proto)
# gRPC's standard health protocol, for C++ clients of irisd's health service
# (C++ only: a Python package named grpc would hide grpcio).
set(IRIS_GRPC_PROTO_FILES
  ${CMAKE_CURRENT_SOURCE_DIR}/grpc/health/v1/health.proto)

find_program(GRPC_CPP_PLUGIN grpc_cpp_plugin REQUIRED)
set(generated_dir ${CMAKE_CURRENT_BINARY_DIR}/gen)
file(MAKE_DIRECTORY ${generated_dir})
set(generated_srcs)
foreach(proto ${IRIS_PROTO_FILES} ${IRIS_GRPC_PROTO_FILES})
  get_filename_component(name ${proto} NAME_WE)
  file(RELATIVE_PATH relative ${CMAKE_CURRENT_SOURCE_DIR} ${proto})
  get_filename_component(relative_dir ${relative} DIRECTORY)
  set(base ${generated_dir}/${relative_dir}/${name})
  list(APPEND generated_srcs ${base}.pb.cc ${base}.grpc.pb.cc)
  add_custom_command(
    OUTPUT ${base}.pb.cc ${base}.pb.h ${base}.grpc.pb.cc ${base}.grpc.pb.h
    COMMAND protobuf::protoc
      --proto_path=${CMAKE_CURRENT_SOURCE_DIR}
      --cpp_out=${generated_dir}
      --grpc_out=${generated_dir}
      --plugin=protoc-gen-grpc=${GRPC_CPP_PLUGIN}
      ${proto}
    DEPENDS ${proto}
    COMMENT "protoc ${name}.proto")
endforeach()

add_library(iris_proto STATIC ${generated_srcs})
add_library(iris::proto ALIAS iris_proto)
# Installed under include/iris/proto: grpc/health/ must not land beside gRPC's own headers.
target_include_directories(iris_proto SYSTEM PUBLIC
  $<BUILD_INTERFACE:${generated_dir}> $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}/iris/proto>)
target_link_libraries(iris_proto PUBLIC protobuf::libprotobuf gRPC::grpc++)
set_target_properties(iris_proto PROPERTIES EXPORT_NAME proto)
install(TARGETS iris_proto EXPORT IrisTargets ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR} COMPONENT dev)
install(DIRECTORY ${generated_dir}/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/iris/proto COMPONENT dev
        FILES_MATCHING PATTERN "*.h")
# The API itself, for clients in other languages.
install(FILES ${IRIS_PROTO_FILES} DESTINATION ${CMAKE_INSTALL_DATADIR}/iris/proto/iris/v1
        COMPONENT dev)

# Python stubs for clients and the end-to-end tests (Debian's python3-grpcio).
find_program(GRPC_PYTHON_PLUGIN grpc_python_plugin)
if(GRPC_PYTHON_PLUGIN)
  set(python_dir ${CMAKE_CURRENT_BINARY_DIR}/python)
  set(python_outputs)
  foreach(proto ${IRIS_PROTO_FILES})
    get_filename_component(name ${proto} NAME_WE)
    list(APPEND python_outputs ${python_dir}/iris/v1/${name}_pb2.py ${python_dir}/iris/v1/${name}_pb2_grpc.py)
  endforeach()
  add_custom_command(
    OUTPUT ${python_outputs}
    COMMAND ${CMAKE_COMMAND} -E make_directory ${python_dir}
    COMMAND protobuf::protoc
      --proto_path=${CMAKE_CURRENT_SOURCE_DIR}
      --python_out=${python_dir}
      --grpc_out=${python_dir}
      --plugin=protoc-gen-grpc=${GRPC_PYTHON_PLUGIN}
      ${IRIS_PROTO_FILES}
    COMMAND ${CMAKE_COMMAND} -E touch ${python_dir}/iris/__init__.py ${python_dir}/iris/v1/__init__.py
    DEPENDS ${IRIS_PROTO_FILES}
    COMMENT "protoc python stubs")
  add_custom_target(iris_proto_python ALL DEPENDS ${python_outputs})
  set(IRIS_PYTHON_STUBS_DIR ${python_dir} PARENT_SCOPE)
  # Debian's python3 reads /usr/lib/python3/dist-packages (the python3-iris package).
  set(IRIS_INSTALL_PYTHONDIR lib/python3/dist-packages CACHE STRING
      "Where the Python stubs are installed, relative to the prefix")
  install(DIRECTORY ${python_dir}/iris DESTINATION ${IRIS_INSTALL_PYTHONDIR} COMPONENT python
          FILES_MATCHING PATTERN "*.py")
endif()
