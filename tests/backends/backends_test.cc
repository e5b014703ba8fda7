// The build's registry: every scheme it was configured with.
#include "iris/backends/backends.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

namespace iris::backends {
namespace {

using ::testing::Contains;

TEST(Backends, TheRegistryOpensTheSimulatedCamera) {
  EXPECT_THAT(AllBackends().Schemes(), Contains("sim"));
  auto camera = AllBackends().Open("sim:checkerboard?width=64&height=48");
  ASSERT_TRUE(camera.ok()) << camera.status();
  EXPECT_EQ((*camera)->Info().uri.rfind("sim:", 0), 0u) << (*camera)->Info().uri;
}

TEST(Backends, TheRegistryIsBuiltOnce) { EXPECT_EQ(&AllBackends(), &AllBackends()); }

}  // namespace
}  // namespace iris::backends
