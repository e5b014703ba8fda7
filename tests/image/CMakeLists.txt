iris_add_test(NAME image_decode_test SRCS image_decode_test.cc
  DEPS iris::test_support iris::image iris::opencv ZLIB::ZLIB)
