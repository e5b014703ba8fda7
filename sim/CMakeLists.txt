iris_add_library(NAME iris_sim ALIAS iris::sim
  SRCS scene.cc renderer.cc sim_camera.cc views.cc pattern.cc aruco_markers.cc random.cc
       print_effects.cc
  PUBLIC_DEPS iris::drivers iris::geometry
  PRIVATE_DEPS fmt::fmt yaml-cpp PkgConfig::APRILTAG iris::opencv_aruco Threads::Threads)
