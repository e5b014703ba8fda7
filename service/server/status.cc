#include "status.h"

#include <fmt/format.h>

namespace iris::service {

namespace {
constexpr size_t kEchoedBytes = 64;
}  // namespace

std::string Echo(std::string_view input) {
  if (input.size() <= kEchoedBytes) return std::string(input);
  return fmt::format("{}... ({} bytes)", input.substr(0, kEchoedBytes), input.size());
}

absl::Status CheckIdLength(std::string_view what, std::string_view id) {
  if (id.size() <= kMaxIdBytes) return absl::OkStatus();
  return absl::InvalidArgumentError(fmt::format("{} '{}' is {} bytes long; ids are at most {}",
                                                what, Echo(id), id.size(), kMaxIdBytes));
}

std::string CapStatusMessage(std::string_view message) {
  if (message.size() <= kMaxStatusMessageBytes) return std::string(message);
  constexpr std::string_view kCut = "... (message cut)";
  return std::string(message.substr(0, kMaxStatusMessageBytes - kCut.size())) + std::string(kCut);
}

}  // namespace iris::service
