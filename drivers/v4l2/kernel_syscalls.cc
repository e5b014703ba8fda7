#include <fcntl.h>
#include <sys/ioctl.h>
#include <sys/mman.h>
#include <unistd.h>

#include <algorithm>
#include <charconv>
#include <filesystem>
#include <system_error>
#include <utility>

#include "iris/drivers/v4l2/v4l2_syscalls.h"

namespace iris::drivers::v4l2 {
namespace {

// The number of "videoN", or -1 for any other name.
int VideoNodeNumber(std::string_view name) {
  constexpr std::string_view kPrefix = "video";
  if (name.size() <= kPrefix.size() || name.substr(0, kPrefix.size()) != kPrefix) return -1;
  const std::string_view digits = name.substr(kPrefix.size());
  int number = -1;
  auto [end, ec] = std::from_chars(digits.data(), digits.data() + digits.size(), number);
  if (ec != std::errc() || end != digits.data() + digits.size()) return -1;
  return number;
}

class KernelSyscalls : public V4l2Syscalls {
 public:
  int Open(const char* path, int flags) override { return ::open(path, flags); }
  int Close(int fd) override { return ::close(fd); }
  int Ioctl(int fd, unsigned long request, void* arg) override { return ::ioctl(fd, request, arg); }
  void* Mmap(void* addr, size_t length, int prot, int flags, int fd, off_t offset) override {
    return ::mmap(addr, length, prot, flags, fd, offset);
  }
  int Munmap(void* addr, size_t length) override { return ::munmap(addr, length); }
  int Poll(pollfd* fds, nfds_t nfds, int timeout_ms) override {
    return ::poll(fds, nfds, timeout_ms);
  }

  std::vector<std::string> ListDeviceNodes() override {
    std::vector<std::pair<int, std::string>> found;
    std::error_code error;
    // No /dev or no video nodes (a kernel without V4L2): no cameras.
    for (std::filesystem::directory_iterator it("/dev", error), end; !error && it != end;
         it.increment(error)) {
      const int number = VideoNodeNumber(it->path().filename().native());
      if (number >= 0) found.emplace_back(number, it->path().native());
    }
    std::sort(found.begin(), found.end());
    std::vector<std::string> nodes;
    for (auto& [number, path] : found) nodes.push_back(std::move(path));
    return nodes;
  }
};

}  // namespace

std::shared_ptr<V4l2Syscalls> KernelV4l2Syscalls() {
  static const std::shared_ptr<V4l2Syscalls> kernel = std::make_shared<KernelSyscalls>();
  return kernel;
}

}  // namespace iris::drivers::v4l2
