#include "iris/drivers/camera_uri.h"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <cctype>
#include <charconv>
#include <cmath>
#include <cstdlib>
#include <type_traits>

#include "absl/status/status.h"

namespace iris::drivers {
namespace {

constexpr std::string_view kExpected =
    "expected <scheme>:<camera>[?key=value&...], e.g. sim:checkerboard?fx=900, v4l2:/dev/video0, "
    "aravis:<device-id>, libcamera:<id>";

// Splits on `sep`; empty pieces are kept unless `skip_empty`.
std::vector<std::string_view> Split(std::string_view text, char sep, bool skip_empty) {
  std::vector<std::string_view> pieces;
  size_t start = 0;
  while (true) {
    const size_t end = text.find(sep, start);
    std::string_view piece = text.substr(start, end == std::string_view::npos ? end : end - start);
    if (!(skip_empty && piece.empty())) pieces.push_back(piece);
    if (end == std::string_view::npos) return pieces;
    start = end + 1;
  }
}

template <typename T>
bool ParseNumber(std::string_view text, T* value) {
  const char* end = text.data() + text.size();
  auto [ptr, ec] = std::from_chars(text.data(), end, *value);
  if (ec != std::errc() || ptr != end || text.empty()) return false;
  // from_chars takes "nan" and "inf"; no camera parameter means either.
  if constexpr (std::is_floating_point_v<T>) return std::isfinite(*value);
  return true;
}

int HexValue(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}

absl::StatusOr<std::string> PercentDecode(std::string_view text) {
  std::string out;
  out.reserve(text.size());
  for (size_t i = 0; i < text.size(); ++i) {
    if (text[i] != '%') {
      out.push_back(text[i]);
      continue;
    }
    if (i + 2 >= text.size() + 0 || HexValue(text[i + 1]) < 0 || HexValue(text[i + 2]) < 0) {
      return absl::InvalidArgumentError(
          fmt::format("bad percent escape in '{}'; expected %XX with two hex digits", text));
    }
    out.push_back(char(HexValue(text[i + 1]) * 16 + HexValue(text[i + 2])));
    i += 2;
  }
  return out;
}

// Percent-encodes what would end a URI path, key or value early.
std::string PercentEncode(std::string_view text) {
  std::string out;
  for (char c : text) {
    if (c == '%' || c == '&' || c == '=' || c == '?' || c == '#' || c == ' ') {
      out += fmt::format("%{:02X}", static_cast<unsigned char>(c));
    } else {
      out.push_back(c);
    }
  }
  return out;
}

}  // namespace

absl::StatusOr<CameraUri> ParseCameraUri(std::string_view uri) {
  const size_t colon = uri.find(':');
  if (colon == std::string_view::npos || colon == 0) {
    return absl::InvalidArgumentError(
        fmt::format("camera URI '{}' has no scheme; {}", uri, kExpected));
  }
  CameraUri parsed;
  parsed.scheme = std::string(uri.substr(0, colon));
  for (char c : parsed.scheme) {
    if (!std::islower(static_cast<unsigned char>(c)) &&
        !std::isdigit(static_cast<unsigned char>(c))) {
      return absl::InvalidArgumentError(
          fmt::format("camera URI '{}': scheme '{}' must be lower-case letters or digits; {}", uri,
                      parsed.scheme, kExpected));
    }
  }
  std::string_view rest = uri.substr(colon + 1);
  const size_t question = rest.find('?');
  auto path = PercentDecode(rest.substr(0, question));
  if (!path.ok()) return path.status();
  parsed.path = *path;
  if (parsed.path.empty()) {
    return absl::InvalidArgumentError(fmt::format("camera URI '{}' names no camera after '{}:'; {}",
                                                  uri, parsed.scheme, kExpected));
  }
  if (question != std::string_view::npos) {
    for (std::string_view pair : Split(rest.substr(question + 1), '&', true)) {
      const size_t eq = pair.find('=');
      if (eq == std::string_view::npos || eq == 0) {
        return absl::InvalidArgumentError(
            fmt::format("camera URI '{}': query item '{}' is not key=value", uri, pair));
      }
      auto key = PercentDecode(pair.substr(0, eq));
      auto value = PercentDecode(pair.substr(eq + 1));
      if (!key.ok()) return key.status();
      if (!value.ok()) return value.status();
      if (!parsed.query.emplace(*key, *value).second) {
        return absl::InvalidArgumentError(
            fmt::format("camera URI '{}': key '{}' is given twice", uri, *key));
      }
    }
  }
  return parsed;
}

std::string CameraUri::Get(std::string_view key, std::string_view fallback) const {
  auto it = query.find(std::string(key));
  return it == query.end() ? std::string(fallback) : it->second;
}

absl::StatusOr<double> CameraUri::GetDouble(std::string_view key, double fallback) const {
  auto it = query.find(std::string(key));
  if (it == query.end()) return fallback;
  double value;
  if (!ParseNumber(it->second, &value)) {
    return absl::InvalidArgumentError(fmt::format("'{}={}': expected a number", key, it->second));
  }
  return value;
}

absl::StatusOr<int> CameraUri::GetInt(std::string_view key, int fallback) const {
  auto it = query.find(std::string(key));
  if (it == query.end()) return fallback;
  int value;
  if (!ParseNumber(it->second, &value)) {
    return absl::InvalidArgumentError(
        fmt::format("'{}={}': expected a whole number", key, it->second));
  }
  return value;
}

absl::StatusOr<int> CameraUri::GetIntInRange(std::string_view key, int fallback, int min, int max,
                                             std::string_view expected) const {
  absl::StatusOr<int> value = GetInt(key, fallback);
  if (!value.ok() || (*value >= min && *value <= max)) return value;
  return absl::InvalidArgumentError(
      fmt::format("camera URI key {} = {}: expected {}", key, *value, expected));
}

absl::StatusOr<std::vector<double>> CameraUri::GetDoubles(std::string_view key) const {
  std::vector<double> values;
  auto it = query.find(std::string(key));
  if (it == query.end()) return values;
  for (std::string_view item : Split(it->second, ',', false)) {
    double value;
    if (!ParseNumber(item, &value)) {
      return absl::InvalidArgumentError(
          fmt::format("'{}={}': item '{}' is not a number; expected numbers separated by commas",
                      key, it->second, item));
    }
    values.push_back(value);
  }
  return values;
}

absl::Status CameraUri::CheckKeys(const std::vector<std::string_view>& known) const {
  for (const auto& [key, value] : query) {
    bool found = false;
    for (std::string_view k : known) found = found || k == key;
    if (!found) {
      return absl::InvalidArgumentError(
          fmt::format("unknown key '{}' for a {}: camera; known keys: {}", key, scheme,
                      fmt::join(known, ", ")));
    }
  }
  return absl::OkStatus();
}

std::string CameraUri::ToString() const {
  std::string text = fmt::format("{}:{}", scheme, PercentEncode(path));
  char separator = '?';
  for (const auto& [key, value] : query) {  // std::map: sorted
    text += fmt::format("{}{}={}", separator, PercentEncode(key), PercentEncode(value));
    separator = '&';
  }
  return text;
}

}  // namespace iris::drivers
