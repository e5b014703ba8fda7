iris_add_test(NAME camera_models_test SRCS camera_models_test.cc DEPS iris::geometry)
iris_add_test(NAME target_test SRCS target_test.cc DEPS iris::geometry)
iris_add_test(NAME rigid3_test SRCS rigid3_test.cc DEPS iris::geometry)
