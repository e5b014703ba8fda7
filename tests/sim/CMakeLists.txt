# tests for sim
iris_add_test(NAME sim_scene_test SRCS scene_test.cc DEPS iris::sim fmt::fmt)
iris_add_test(NAME sim_renderer_test SRCS renderer_test.cc
  DEPS iris::sim iris::opencv_aruco PkgConfig::APRILTAG fmt::fmt)
iris_add_test(NAME sim_camera_test SRCS sim_camera_test.cc DEPS iris::sim iris::test_support fmt::fmt)
iris_add_test(NAME sim_print_effects_test SRCS print_effects_test.cc
  DEPS iris::sim iris::drivers iris::opencv fmt::fmt)
iris_add_test(NAME sim_rig_test SRCS rig_test.cc DEPS iris::sim iris::opencv iris::test_support fmt::fmt)
