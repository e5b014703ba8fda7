iris_add_library(NAME iris_sim ALIAS iris::sim
  SRCS scene.cc renderer.cc sim_camera.cc
  PUBLIC_DEPS iris::drivers iris::geometry
  PRIVATE_DEPS fmt::fmt yaml-cpp iris::opencv PkgConfig::APRILTAG)
