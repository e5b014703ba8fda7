// irisd's settings in process: defaults, the config file, flags over it, and
// the errors a person reads when the file or a value is wrong.
#include "iris/server/daemon_config.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <string>

#include "test_support.h"

namespace iris::service {
namespace {

using test_support::TempDir;
using ::testing::ElementsAre;
using ::testing::HasSubstr;

constexpr const char* kFullConfig = R"(listen: 0.0.0.0:6000
cameras:
  - "sim:checkerboard?fps=30"
  - "sim:aprilgrid"
discover: true
store: /var/lib/iris/store
tls_cert: server.crt
tls_key: server.key
token_file: token
max_streams_per_camera: 4
stream_queue_frames: 8
max_streams_per_client: 2
stream_idle_timeout_s: 12.5
session_lease_s: 45
)";

TEST(LoadDaemonConfig, WithoutFileOrFlagsGivesTheDefaults) {
  absl::StatusOr<DaemonConfig> config = LoadDaemonConfig({});
  ASSERT_TRUE(config.ok()) << config.status();
  EXPECT_EQ(config->listen, "127.0.0.1:50051");
  EXPECT_TRUE(config->cameras.empty());
  EXPECT_FALSE(config->discover);
  EXPECT_EQ(config->store_dir, "iris-store");
  EXPECT_EQ(config->tls_cert_file, "");
  EXPECT_EQ(config->tls_key_file, "");
  EXPECT_EQ(config->token_file, "");
  EXPECT_EQ(config->max_streams_per_camera, CameraServiceOptions{}.max_streams_per_camera);
  EXPECT_EQ(config->stream_queue_frames, CameraServiceOptions{}.stream_queue_frames);
  EXPECT_EQ(config->max_streams_per_client, CameraServiceOptions{}.max_streams_per_client);
  EXPECT_EQ(config->stream_idle_timeout_s, 30);
  EXPECT_EQ(config->session_lease_s, 30);
}

TEST(LoadDaemonConfig, ReadsEverySettingFromTheFile) {
  TempDir dir("daemon_config");
  absl::StatusOr<DaemonConfig> config =
      LoadDaemonConfig({.config_path = dir.File("irisd.yaml", kFullConfig)});
  ASSERT_TRUE(config.ok()) << config.status();
  EXPECT_EQ(config->listen, "0.0.0.0:6000");
  EXPECT_THAT(config->cameras, ElementsAre("sim:checkerboard?fps=30", "sim:aprilgrid"));
  EXPECT_TRUE(config->discover);
  EXPECT_EQ(config->store_dir, "/var/lib/iris/store");
  EXPECT_EQ(config->tls_cert_file, "server.crt");
  EXPECT_EQ(config->tls_key_file, "server.key");
  EXPECT_EQ(config->token_file, "token");
  EXPECT_EQ(config->max_streams_per_camera, 4);
  EXPECT_EQ(config->stream_queue_frames, 8);
  EXPECT_EQ(config->max_streams_per_client, 2);
  EXPECT_EQ(config->stream_idle_timeout_s, 12.5);
  EXPECT_EQ(config->session_lease_s, 45);
}

TEST(LoadDaemonConfig, FlagsOverrideTheFileAndLeaveTheRest) {
  TempDir dir("daemon_config");
  DaemonFlags flags{.config_path = dir.File("irisd.yaml", kFullConfig)};
  flags.listen = "127.0.0.1:0";
  flags.cameras = {"sim:charuco"};
  flags.discover = false;
  flags.stream_queue_frames = 2;
  flags.stream_idle_timeout_s = 0;
  absl::StatusOr<DaemonConfig> config = LoadDaemonConfig(flags);
  ASSERT_TRUE(config.ok()) << config.status();
  EXPECT_EQ(config->listen, "127.0.0.1:0");
  EXPECT_THAT(config->cameras, ElementsAre("sim:charuco"));
  EXPECT_FALSE(config->discover);
  EXPECT_EQ(config->stream_queue_frames, 2);
  EXPECT_EQ(config->store_dir, "/var/lib/iris/store");
  EXPECT_EQ(config->max_streams_per_camera, 4);
  EXPECT_EQ(config->token_file, "token");
  EXPECT_EQ(config->stream_idle_timeout_s, 0);
  EXPECT_EQ(config->max_streams_per_client, 2);
}

TEST(LoadDaemonConfig, StreamsPerClientAndIdleTimeoutOutOfRangeAreRefusedNamingTheSetting) {
  absl::StatusOr<DaemonConfig> config = LoadDaemonConfig({.max_streams_per_client = 0});
  ASSERT_FALSE(config.ok());
  EXPECT_THAT(config.status().message(),
              HasSubstr("max_streams_per_client = 0: expected 1 to max_streams_per_camera (32)"));
  config = LoadDaemonConfig({.max_streams_per_camera = 3, .max_streams_per_client = 4});
  ASSERT_FALSE(config.ok());
  EXPECT_THAT(config.status().message(), HasSubstr("max_streams_per_client = 4"));
  config = LoadDaemonConfig({.stream_idle_timeout_s = -1});
  ASSERT_FALSE(config.ok());
  EXPECT_THAT(config.status().message(), HasSubstr("stream_idle_timeout_s = -1: expected"));
}

TEST(LoadDaemonConfig, AMissingFileIsAnErrorNamingIt) {
  absl::StatusOr<DaemonConfig> config =
      LoadDaemonConfig({.config_path = "/nonexistent/irisd.yaml"});
  EXPECT_TRUE(absl::IsInvalidArgument(config.status())) << config.status();
  EXPECT_THAT(config.status().message(), HasSubstr("config /nonexistent/irisd.yaml"));
}

TEST(LoadDaemonConfig, BadYamlIsAnErrorNamingTheFile) {
  TempDir dir("daemon_config");
  const std::string path = dir.File("irisd.yaml", "listen: [127.0.0.1:50051\n");
  absl::StatusOr<DaemonConfig> config = LoadDaemonConfig({.config_path = path});
  EXPECT_TRUE(absl::IsInvalidArgument(config.status())) << config.status();
  EXPECT_THAT(config.status().message(), HasSubstr("config " + path));
}

TEST(LoadDaemonConfig, AFileThatIsNotAMapIsAnError) {
  TempDir dir("daemon_config");
  const std::string path = dir.File("irisd.yaml", "- listen\n- cameras\n");
  absl::StatusOr<DaemonConfig> config = LoadDaemonConfig({.config_path = path});
  EXPECT_TRUE(absl::IsInvalidArgument(config.status())) << config.status();
  EXPECT_THAT(config.status().message(), HasSubstr("expected a map"));
}

TEST(LoadDaemonConfig, AValueOfTheWrongTypeIsAnErrorNamingItsKey) {
  TempDir dir("daemon_config");
  const std::string path = dir.File("irisd.yaml", "max_streams_per_camera: many\n");
  absl::StatusOr<DaemonConfig> config = LoadDaemonConfig({.config_path = path});
  EXPECT_TRUE(absl::IsInvalidArgument(config.status())) << config.status();
  EXPECT_THAT(config.status().message(), HasSubstr("config " + path + ": max_streams_per_camera"));

  const std::string cameras = dir.File("cameras.yaml", "cameras:\n  uri: sim:checkerboard\n");
  config = LoadDaemonConfig({.config_path = cameras});
  EXPECT_TRUE(absl::IsInvalidArgument(config.status())) << config.status();
  EXPECT_THAT(config.status().message(), HasSubstr("cameras"));
}

// As irisd always did: keys it does not know (say, of a newer version) are
// passed over, not refused.
TEST(LoadDaemonConfig, UnknownKeysAreIgnored) {
  TempDir dir("daemon_config");
  absl::StatusOr<DaemonConfig> config = LoadDaemonConfig(
      {.config_path = dir.File("irisd.yaml", "listen: 127.0.0.1:7000\nlog_level: debug\n")});
  ASSERT_TRUE(config.ok()) << config.status();
  EXPECT_EQ(config->listen, "127.0.0.1:7000");
}

TEST(LoadDaemonConfig, AnEmptyFileKeepsTheDefaults) {
  TempDir dir("daemon_config");
  absl::StatusOr<DaemonConfig> config =
      LoadDaemonConfig({.config_path = dir.File("irisd.yaml", "")});
  ASSERT_TRUE(config.ok()) << config.status();
  EXPECT_EQ(config->listen, "127.0.0.1:50051");
}

TEST(LoadDaemonConfig, StreamQueueOutsideOneToSixtyFourIsRefusedFromFileOrFlag) {
  TempDir dir("daemon_config");
  absl::StatusOr<DaemonConfig> config =
      LoadDaemonConfig({.config_path = dir.File("irisd.yaml", "stream_queue_frames: 65\n")});
  EXPECT_TRUE(absl::IsInvalidArgument(config.status())) << config.status();
  EXPECT_THAT(config.status().message(), HasSubstr("stream_queue_frames = 65: expected 1 to 64"));

  config = LoadDaemonConfig({.stream_queue_frames = 0});
  EXPECT_THAT(config.status().message(), HasSubstr("stream_queue_frames = 0: expected 1 to 64"));
  // A good flag mends a bad file.
  config = LoadDaemonConfig({.config_path = dir.File("irisd.yaml"), .stream_queue_frames = 64});
  ASSERT_TRUE(config.ok()) << config.status();
  EXPECT_EQ(config->stream_queue_frames, 64);
}

TEST(LoadDaemonConfig, ImageLimitsComeFromTheFileOrFlagsAndMustBePositive) {
  TempDir dir;
  const std::string path =
      dir.File("irisd.yaml", "max_image_megapixels: 12\nimage_memory_mib: 700\n");
  absl::StatusOr<DaemonConfig> config = LoadDaemonConfig({.config_path = path});
  ASSERT_TRUE(config.ok()) << config.status();
  EXPECT_EQ(config->max_image_megapixels, 12);
  EXPECT_EQ(config->image_memory_mib, 700);
  config = LoadDaemonConfig({.config_path = path, .max_image_megapixels = 20});
  ASSERT_TRUE(config.ok()) << config.status();
  EXPECT_EQ(config->max_image_megapixels, 20);
  EXPECT_EQ(config->image_memory_mib, 700);
  // The defaults: 50 MP, and one such image's working memory.
  config = LoadDaemonConfig({});
  ASSERT_TRUE(config.ok()) << config.status();
  EXPECT_EQ(config->max_image_megapixels, 50);
  EXPECT_EQ(config->image_memory_mib, 2670);

  config = LoadDaemonConfig({.image_memory_mib = 0});
  EXPECT_THAT(config.status().message(), HasSubstr("image_memory_mib = 0: expected at least 1"));
  config = LoadDaemonConfig({.config_path = dir.File("bad.yaml", "max_image_megapixels: -3\n")});
  EXPECT_THAT(config.status().message(),
              HasSubstr("max_image_megapixels = -3: expected at least 1"));
}

TEST(LoadDaemonConfig, NoStreamsPerCameraIsRefused) {
  TempDir dir("daemon_config");
  absl::StatusOr<DaemonConfig> config =
      LoadDaemonConfig({.config_path = dir.File("irisd.yaml", "max_streams_per_camera: 0\n")});
  EXPECT_TRUE(absl::IsInvalidArgument(config.status())) << config.status();
  EXPECT_THAT(config.status().message(),
              HasSubstr("max_streams_per_camera = 0: expected at least 1"));
}

TEST(LoadDaemonConfig, ASessionLeaseThatIsNotPositiveIsRefusedFromFileOrFlag) {
  TempDir dir("daemon_config");
  absl::StatusOr<DaemonConfig> config =
      LoadDaemonConfig({.config_path = dir.File("irisd.yaml", "session_lease_s: 0\n")});
  EXPECT_EQ(config.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(config.status().message(), HasSubstr("session_lease_s = 0"));
  DaemonFlags flags;
  flags.session_lease_s = -1;
  EXPECT_EQ(LoadDaemonConfig(flags).status().code(), absl::StatusCode::kInvalidArgument);
  flags.session_lease_s = 2;
  ASSERT_TRUE(LoadDaemonConfig(flags).ok());
  EXPECT_EQ(LoadDaemonConfig(flags)->session_lease_s, 2);
}

TEST(ReadTokenFile, TakesTheFirstLineWithoutTrailingSpace) {
  TempDir dir("daemon_config");
  absl::StatusOr<std::string> token = ReadTokenFile(dir.File("token", "s3cret \t\nsecond\n"));
  ASSERT_TRUE(token.ok()) << token.status();
  EXPECT_EQ(*token, "s3cret");
  token = ReadTokenFile("");
  ASSERT_TRUE(token.ok()) << token.status();
  EXPECT_EQ(*token, "");
}

TEST(ReadTokenFile, AMissingOrEmptyFileIsAnErrorNamingIt) {
  TempDir dir("daemon_config");
  absl::StatusOr<std::string> token = ReadTokenFile("/nonexistent/token");
  EXPECT_TRUE(absl::IsNotFound(token.status())) << token.status();
  EXPECT_THAT(token.status().message(), HasSubstr("/nonexistent/token"));
  const std::string empty = dir.File("token", "\n");
  token = ReadTokenFile(empty);
  EXPECT_TRUE(absl::IsInvalidArgument(token.status())) << token.status();
  EXPECT_THAT(token.status().message(), HasSubstr(empty));
}

TEST(LoadDaemonConfig, MetricsAndLogFormatComeFromTheFileAndFlagsOverrideThem) {
  TempDir dir("daemon_config");
  absl::StatusOr<DaemonConfig> config = LoadDaemonConfig({});
  ASSERT_TRUE(config.ok()) << config.status();
  EXPECT_EQ(config->metrics, "") << "off by default";
  EXPECT_EQ(config->log_format, "text");

  const std::string path = dir.File("irisd.yaml", "metrics: 127.0.0.1:9464\nlog_format: json\n");
  config = LoadDaemonConfig({.config_path = path});
  ASSERT_TRUE(config.ok()) << config.status();
  EXPECT_EQ(config->metrics, "127.0.0.1:9464");
  EXPECT_EQ(config->log_format, "json");

  DaemonFlags flags{.config_path = path};
  flags.metrics = "0.0.0.0:9100";
  flags.log_format = "text";
  config = LoadDaemonConfig(flags);
  ASSERT_TRUE(config.ok()) << config.status();
  EXPECT_EQ(config->metrics, "0.0.0.0:9100");
  EXPECT_EQ(config->log_format, "text");
}

TEST(LoadDaemonConfig, ALogFormatOtherThanTextOrJsonIsRefused) {
  DaemonFlags flags;
  flags.log_format = "xml";
  absl::StatusOr<DaemonConfig> config = LoadDaemonConfig(flags);
  EXPECT_TRUE(absl::IsInvalidArgument(config.status())) << config.status();
  EXPECT_THAT(config.status().message(), HasSubstr("log_format = xml: expected text or json"));
}

}  // namespace
}  // namespace iris::service
