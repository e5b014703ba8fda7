iris_add_library(NAME iris_geometry ALIAS iris::geometry
  SRCS camera_models.cc rigid3.cc target.cc
  PUBLIC_DEPS absl::statusor absl::status
  PRIVATE_DEPS fmt::fmt yaml-cpp)
