#include "iris/drivers/camera_uri.h"

#include <gtest/gtest.h>

#include <string>
#include <vector>

namespace iris::drivers {
namespace {

CameraUri Parse(std::string_view text) {
  auto uri = ParseCameraUri(text);
  EXPECT_TRUE(uri.ok()) << uri.status();
  return uri.ok() ? *uri : CameraUri{};
}

// The error for a malformed URI; fails the test when it parses.
std::string ParseError(std::string_view text) {
  auto uri = ParseCameraUri(text);
  EXPECT_EQ(uri.status().code(), absl::StatusCode::kInvalidArgument) << text;
  return std::string(uri.status().message());
}

TEST(ParseCameraUri, SplitsSchemePathAndQuery) {
  const CameraUri uri = Parse("sim:checkerboard?fx=900&seed=1");
  EXPECT_EQ(uri.scheme, "sim");
  EXPECT_EQ(uri.path, "checkerboard");
  EXPECT_EQ(uri.query, (std::map<std::string, std::string>{{"fx", "900"}, {"seed", "1"}}));
}

TEST(ParseCameraUri, TakesDevicePathsWithSlashesAndColons) {
  EXPECT_EQ(Parse("v4l2:/dev/video0").path, "/dev/video0");
  EXPECT_TRUE(Parse("v4l2:/dev/video0").query.empty());
  EXPECT_EQ(Parse("aravis:Aravis-Fake-GV01").path, "Aravis-Fake-GV01");
  const CameraUri libcamera = Parse("libcamera:/base/soc/i2c0mux/i2c@1/imx219@10");
  EXPECT_EQ(libcamera.scheme, "libcamera");
  EXPECT_EQ(libcamera.path, "/base/soc/i2c0mux/i2c@1/imx219@10");
  // Only the first colon ends the scheme.
  EXPECT_EQ(Parse("aravis:00:11:22").path, "00:11:22");
  EXPECT_EQ(Parse("v4l2:x").scheme, "v4l2");  // digits are fine in a scheme
}

TEST(ParseCameraUri, PercentDecodesPathKeysAndValues) {
  const CameraUri uri = Parse("aravis:My%20Camera%2fA?name=a%26b%3Dc&k%3d=%3F&empty=");
  EXPECT_EQ(uri.path, "My Camera/A");
  EXPECT_EQ(uri.Get("name"), "a&b=c");
  EXPECT_EQ(uri.Get("k="), "?");
  EXPECT_EQ(uri.Get("empty", "fallback"), "");
}

TEST(ParseCameraUri, DecodesOnlyAfterSplitting) {
  // Escaped separators are data, not structure.
  const CameraUri uri = Parse("sim:a%3Fb?x=1%262");
  EXPECT_EQ(uri.path, "a?b");
  EXPECT_EQ(uri.query, (std::map<std::string, std::string>{{"x", "1&2"}}));
}

TEST(ParseCameraUri, IgnoresEmptyQueryItems) {
  EXPECT_TRUE(Parse("sim:board?").query.empty());
  EXPECT_EQ(Parse("sim:board?a=1&&b=2&").query.size(), 2u);
}

TEST(ParseCameraUri, RejectsMissingScheme) {
  for (const char* text : {"checkerboard", "/dev/video0", ":board", ""}) {
    const std::string message = ParseError(text);
    EXPECT_NE(message.find("no scheme"), std::string::npos) << message;
    EXPECT_NE(message.find("expected <scheme>:<camera>"), std::string::npos) << message;
  }
}

TEST(ParseCameraUri, RejectsSchemeOutsideLowerCaseLettersAndDigits) {
  for (const char* text : {"Sim:board", "v4l-2:/dev/video0", "s m:x"}) {
    EXPECT_NE(ParseError(text).find("lower-case"), std::string::npos) << text;
  }
}

TEST(ParseCameraUri, RejectsEmptyCamera) {
  for (const char* text : {"sim:", "sim:?fx=1"}) {
    const std::string message = ParseError(text);
    EXPECT_NE(message.find("names no camera"), std::string::npos) << message;
  }
}

TEST(ParseCameraUri, RejectsQueryItemThatIsNotKeyValue) {
  for (const char* text : {"sim:board?fx", "sim:board?=900", "sim:board?fx=1&seed"}) {
    const std::string message = ParseError(text);
    EXPECT_NE(message.find("is not key=value"), std::string::npos) << message;
  }
}

TEST(ParseCameraUri, RejectsDuplicateKey) {
  const std::string message = ParseError("sim:board?fx=900&fx=800");
  EXPECT_NE(message.find("'fx' is given twice"), std::string::npos) << message;
  // Also when only the decoded keys are equal.
  ParseError("sim:board?fx=900&f%78=800");
}

TEST(ParseCameraUri, RejectsBadPercentEscapes) {
  for (const char* text : {"sim:board%", "sim:board%4", "sim:board%zz", "sim:board?fx=9%g0",
                           "sim:board?f%=1", "sim:%2"}) {
    const std::string message = ParseError(text);
    EXPECT_NE(message.find("bad percent escape"), std::string::npos) << message;
  }
}

TEST(CameraUri, GetReturnsValueOrFallback) {
  const CameraUri uri = Parse("sim:board?pattern=aprilgrid");
  EXPECT_EQ(uri.Get("pattern"), "aprilgrid");
  EXPECT_EQ(uri.Get("missing"), "");
  EXPECT_EQ(uri.Get("missing", "checkerboard"), "checkerboard");
}

TEST(CameraUri, GetDoubleParsesNumbers) {
  const CameraUri uri = Parse("sim:board?fx=900.5&k1=-0.28&big=1e3");
  EXPECT_EQ(*uri.GetDouble("fx", 0), 900.5);
  EXPECT_EQ(*uri.GetDouble("k1", 0), -0.28);
  EXPECT_EQ(*uri.GetDouble("big", 0), 1000);
  EXPECT_EQ(*uri.GetDouble("fy", 850), 850);
}

TEST(CameraUri, GetDoubleRejectsWhatIsNotAFiniteNumber) {
  for (const char* value : {"abc", "12abc", "", " 1", "nan", "inf", "-inf", "1e999"}) {
    const CameraUri uri = Parse(std::string("sim:board?fx=") + value);
    auto fx = uri.GetDouble("fx", 0);
    EXPECT_EQ(fx.status().code(), absl::StatusCode::kInvalidArgument) << "fx=" << value;
    EXPECT_NE(fx.status().message().find("expected a number"), absl::string_view::npos)
        << fx.status();
  }
}

TEST(CameraUri, GetIntParsesWholeNumbers) {
  const CameraUri uri = Parse("sim:board?seed=42&offset=-3&half=3.5&huge=99999999999");
  EXPECT_EQ(*uri.GetInt("seed", 0), 42);
  EXPECT_EQ(*uri.GetInt("offset", 0), -3);
  EXPECT_EQ(*uri.GetInt("missing", 7), 7);
  EXPECT_EQ(uri.GetInt("half", 0).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(uri.GetInt("huge", 0).status().code(), absl::StatusCode::kInvalidArgument);
}

TEST(CameraUri, GetIntInRangeNamesTheKeyTheValueAndWhatIsAccepted) {
  const CameraUri uri = Parse("aravis:cam?buffers=70&exact=1&half=3.5");
  EXPECT_EQ(*uri.GetIntInRange("exact", 0, 0, 1, "0 or 1"), 1);
  EXPECT_EQ(*uri.GetIntInRange("missing", 5, 2, 64, "2..64"), 5);
  const absl::StatusOr<int> buffers = uri.GetIntInRange("buffers", 4, 2, 64, "2..64 buffers");
  ASSERT_EQ(buffers.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(buffers.status().message(), "camera URI key buffers = 70: expected 2..64 buffers");
  EXPECT_EQ(uri.GetIntInRange("half", 0, 0, 10, "0..10").status().code(),
            absl::StatusCode::kInvalidArgument);
}

TEST(CameraUri, GetDoublesParsesCommaSeparatedNumbers) {
  const CameraUri uri = Parse("sim:board?dist=-0.28,0.09,0,0,1e-3&one=5");
  EXPECT_EQ(*uri.GetDoubles("dist"), (std::vector<double>{-0.28, 0.09, 0, 0, 0.001}));
  EXPECT_EQ(*uri.GetDoubles("one"), (std::vector<double>{5}));
  EXPECT_TRUE(uri.GetDoubles("missing")->empty());
}

TEST(CameraUri, GetDoublesRejectsEmptyOrBadItems) {
  for (const char* value : {"1,,2", "1,x", "1,", ",1"}) {
    const CameraUri uri = Parse(std::string("sim:board?dist=") + value);
    auto dist = uri.GetDoubles("dist");
    EXPECT_EQ(dist.status().code(), absl::StatusCode::kInvalidArgument) << value;
    EXPECT_NE(dist.status().message().find("is not a number"), absl::string_view::npos)
        << dist.status();
  }
}

TEST(CameraUri, CheckKeysNamesTheUnknownKeyAndTheKnownOnes) {
  const CameraUri uri = Parse("sim:board?fx=900&fz=1");
  const absl::Status status = uri.CheckKeys({"fx", "fy"});
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(status.message().find("'fz'"), absl::string_view::npos) << status;
  EXPECT_NE(status.message().find("fx, fy"), absl::string_view::npos) << status;
  EXPECT_TRUE(uri.CheckKeys({"fx", "fy", "fz"}).ok());
  EXPECT_TRUE(Parse("sim:board").CheckKeys({}).ok());
}

TEST(CameraUri, ToStringSortsKeysAndParsesBackToTheSameUri) {
  EXPECT_EQ(Parse("sim:board?seed=3&fx=900").ToString(), "sim:board?fx=900&seed=3");
  EXPECT_EQ(Parse("v4l2:/dev/video0").ToString(), "v4l2:/dev/video0");
  // Decoded parts that hold a separator are encoded again.
  const CameraUri awkward = Parse("aravis:My%20Camera%3F1?name=a%26b%3Dc&x=50%25");
  EXPECT_EQ(awkward.path, "My Camera?1");
  const std::string text = awkward.ToString();
  EXPECT_EQ(text, "aravis:My%20Camera%3F1?name=a%26b%3Dc&x=50%25");
  const CameraUri back = Parse(text);
  EXPECT_EQ(back.scheme, awkward.scheme);
  EXPECT_EQ(back.path, awkward.path);
  EXPECT_EQ(back.query, awkward.query);
}

}  // namespace
}  // namespace iris::drivers
