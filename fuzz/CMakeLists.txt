# libFuzzer targets (IRIS_FUZZ=ON; scripts/fuzz.sh builds and runs them).
# Each reads what a user or a client can hand Iris, through the entry point
# Iris itself uses; seeds are in corpus/<target>/.
iris_add_fuzzer(NAME target_yaml_fuzzer SRCS target_yaml_fuzzer.cc DEPS iris::geometry)
iris_add_fuzzer(NAME camera_uri_fuzzer SRCS camera_uri_fuzzer.cc DEPS iris::drivers iris::sim)
iris_add_fuzzer(NAME calibration_json_fuzzer SRCS calibration_json_fuzzer.cc
  DEPS iris::calib iris::store)
iris_add_fuzzer(NAME opencv_yaml_fuzzer SRCS opencv_yaml_fuzzer.cc DEPS iris::calib)
iris_add_fuzzer(NAME add_image_fuzzer SRCS add_image_fuzzer.cc DEPS iris::session)
iris_add_fuzzer(NAME image_decode_fuzzer SRCS image_decode_fuzzer.cc DEPS iris::image)
iris_add_fuzzer(NAME convert_fuzzer SRCS convert_fuzzer.cc DEPS iris::drivers)
if(IRIS_WITH_V4L2)
  iris_add_fuzzer(NAME v4l2_ioctl_fuzzer SRCS v4l2_ioctl_fuzzer.cc DEPS iris::v4l2_emulation)
endif()
iris_add_fuzzer(NAME rpc_fuzzer SRCS rpc_fuzzer.cc
  DEPS iris::server iris::camera_backends gRPC::grpc++)
