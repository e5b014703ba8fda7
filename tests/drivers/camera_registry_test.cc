#include "iris/drivers/camera_registry.h"

#include <gtest/gtest.h>

#include <memory>
#include <string>
#include <vector>

#include "absl/status/status.h"

namespace iris::drivers {
namespace {

// A camera that only knows who it is.
class NamedSource : public FrameSource {
 public:
  explicit NamedSource(std::string uri) { info_.uri = std::move(uri); }
  const CameraInfo& Info() const override { return info_; }
  absl::Status Start(const StreamConfig&) override { return absl::OkStatus(); }
  StreamConfig ActiveConfig() const override { return {}; }
  absl::StatusOr<Frame> Grab(absl::Duration) override {
    return absl::DeadlineExceededError("no frames");
  }
  void Stop() override {}
  std::vector<ControlInfo> Controls() const override { return {}; }
  absl::StatusOr<double> GetControl(std::string_view name) const override {
    return UnknownControlError(name, {});
  }
  absl::Status SetControl(std::string_view name, double) override {
    return UnknownControlError(name, {});
  }

 private:
  CameraInfo info_;
};

// What a fake backend was asked; outlives the registry that owns the backend.
struct Calls {
  int opens = 0;
  CameraUri last_uri;
};

class FakeBackend : public CameraBackend {
 public:
  FakeBackend(std::string scheme, std::vector<std::string> cameras, Calls* calls,
              absl::Status enumerate_error = absl::OkStatus())
      : scheme_(std::move(scheme)),
        cameras_(std::move(cameras)),
        calls_(calls),
        enumerate_error_(std::move(enumerate_error)) {}

  std::string_view Scheme() const override { return scheme_; }

  absl::StatusOr<std::vector<CameraInfo>> Enumerate() override {
    if (!enumerate_error_.ok()) return enumerate_error_;
    std::vector<CameraInfo> infos;
    for (const std::string& camera : cameras_) {
      CameraInfo info;
      info.uri = scheme_ + ":" + camera;
      info.backend = scheme_;
      infos.push_back(info);
    }
    return infos;
  }

  absl::StatusOr<std::unique_ptr<FrameSource>> Open(const CameraUri& uri) override {
    ++calls_->opens;
    calls_->last_uri = uri;
    for (const std::string& camera : cameras_) {
      if (camera == uri.path) return std::make_unique<NamedSource>(scheme_ + ":" + camera);
    }
    return absl::NotFoundError("no camera " + uri.path);
  }

 private:
  const std::string scheme_;
  const std::vector<std::string> cameras_;
  Calls* const calls_;
  const absl::Status enumerate_error_;
};

class CameraRegistryTest : public testing::Test {
 protected:
  CameraRegistryTest() {
    registry_.Add(
        std::make_unique<FakeBackend>("fake", std::vector<std::string>{"a", "b"}, &fake_calls_));
    registry_.Add(
        std::make_unique<FakeBackend>("other", std::vector<std::string>{"x"}, &other_calls_));
  }

  Calls fake_calls_;
  Calls other_calls_;
  CameraRegistry registry_;
};

TEST_F(CameraRegistryTest, ListsSchemesInTheOrderAdded) {
  EXPECT_EQ(registry_.Schemes(), (std::vector<std::string>{"fake", "other"}));
}

TEST_F(CameraRegistryTest, OpensThroughTheBackendOfTheScheme) {
  auto source = registry_.Open("other:x?gain=2");
  ASSERT_TRUE(source.ok()) << source.status();
  EXPECT_EQ((*source)->Info().uri, "other:x");
  EXPECT_EQ(fake_calls_.opens, 0);
  EXPECT_EQ(other_calls_.opens, 1);
  EXPECT_EQ(other_calls_.last_uri.scheme, "other");
  EXPECT_EQ(other_calls_.last_uri.path, "x");
  EXPECT_EQ(other_calls_.last_uri.Get("gain"), "2");
}

TEST_F(CameraRegistryTest, UnknownSchemeNamesTheKnownOnes) {
  auto source = registry_.Open("v4l2:/dev/video0");
  ASSERT_EQ(source.status().code(), absl::StatusCode::kInvalidArgument);
  const std::string message(source.status().message());
  EXPECT_NE(message.find("'v4l2'"), std::string::npos) << message;
  EXPECT_NE(message.find("fake, other"), std::string::npos) << message;
  EXPECT_EQ(fake_calls_.opens + other_calls_.opens, 0);
}

TEST_F(CameraRegistryTest, MalformedUriFailsBeforeAnyBackend) {
  EXPECT_EQ(registry_.Open("fake").status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(registry_.Open("fake:a?gain").status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(fake_calls_.opens, 0);
}

TEST_F(CameraRegistryTest, PassesTheBackendsErrorThrough) {
  auto source = registry_.Open("fake:c");
  EXPECT_EQ(source.status().code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(fake_calls_.opens, 1);
}

TEST_F(CameraRegistryTest, EnumeratesEveryBackend) {
  const EnumerationResult result = registry_.EnumerateAll();
  EXPECT_TRUE(result.errors.empty());
  std::vector<std::string> uris;
  for (const CameraInfo& camera : result.cameras) uris.push_back(camera.uri);
  EXPECT_EQ(uris, (std::vector<std::string>{"fake:a", "fake:b", "other:x"}));
}

TEST(CameraRegistry, CollectsBackendErrorsAndListsTheOthers) {
  Calls calls;
  CameraRegistry registry;
  registry.Add(std::make_unique<FakeBackend>("broken", std::vector<std::string>{}, &calls,
                                             absl::PermissionDeniedError("no access to /dev")));
  registry.Add(std::make_unique<FakeBackend>("fake", std::vector<std::string>{"a"}, &calls));
  registry.Add(std::make_unique<FakeBackend>("down", std::vector<std::string>{}, &calls,
                                             absl::UnavailableError("daemon not running")));
  const EnumerationResult result = registry.EnumerateAll();
  ASSERT_EQ(result.cameras.size(), 1u);
  EXPECT_EQ(result.cameras[0].uri, "fake:a");
  ASSERT_EQ(result.errors.size(), 2u);
  EXPECT_EQ(result.errors[0].code(), absl::StatusCode::kPermissionDenied);
  EXPECT_EQ(result.errors[0].message(), "broken: no access to /dev");
  EXPECT_EQ(result.errors[1].code(), absl::StatusCode::kUnavailable);
  EXPECT_EQ(result.errors[1].message(), "down: daemon not running");
}

TEST(CameraRegistry, NoCamerasIsAnEmptyListNotAnError) {
  Calls calls;
  CameraRegistry registry;
  registry.Add(std::make_unique<FakeBackend>("fake", std::vector<std::string>{}, &calls));
  const EnumerationResult result = registry.EnumerateAll();
  EXPECT_TRUE(result.cameras.empty());
  EXPECT_TRUE(result.errors.empty());
}

}  // namespace
}  // namespace iris::drivers
