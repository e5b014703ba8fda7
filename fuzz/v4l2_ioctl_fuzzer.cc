// The V4L2 emulation's system-call surface (drivers/v4l2/testing): a
// sequence of ioctls, mmaps, munmaps, closes and unplugs, each argument
// filled from the input, on a webcam as the kernel's vivid driver models it.
// The emulation must answer every call with a result or an errno; it is the
// reference the V4L2 backend's tests trust.
#include <fcntl.h>
#include <linux/videodev2.h>
#include <sys/mman.h>

#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <memory>
#include <vector>

#include "iris/drivers/v4l2/testing/emulated_v4l2.h"

namespace {

using iris::drivers::v4l2::EmulatedV4l2;

struct Request {
  unsigned long code;
  size_t arg_size;
};

// The requests the emulation implements, and two it does not (ENOTTY).
constexpr Request kRequests[] = {
    {VIDIOC_QUERYCAP, sizeof(v4l2_capability)},
    {VIDIOC_ENUM_FMT, sizeof(v4l2_fmtdesc)},
    {VIDIOC_ENUM_FRAMESIZES, sizeof(v4l2_frmsizeenum)},
    {VIDIOC_ENUM_FRAMEINTERVALS, sizeof(v4l2_frmivalenum)},
    {VIDIOC_G_FMT, sizeof(v4l2_format)},
    {VIDIOC_TRY_FMT, sizeof(v4l2_format)},
    {VIDIOC_S_FMT, sizeof(v4l2_format)},
    {VIDIOC_G_PARM, sizeof(v4l2_streamparm)},
    {VIDIOC_S_PARM, sizeof(v4l2_streamparm)},
    {VIDIOC_REQBUFS, sizeof(v4l2_requestbuffers)},
    {VIDIOC_QUERYBUF, sizeof(v4l2_buffer)},
    {VIDIOC_QBUF, sizeof(v4l2_buffer)},
    {VIDIOC_DQBUF, sizeof(v4l2_buffer)},
    {VIDIOC_STREAMON, sizeof(int)},
    {VIDIOC_STREAMOFF, sizeof(int)},
    {VIDIOC_QUERYCTRL, sizeof(v4l2_queryctrl)},
    {VIDIOC_QUERYMENU, sizeof(v4l2_querymenu)},
    {VIDIOC_G_CTRL, sizeof(v4l2_control)},
    {VIDIOC_S_CTRL, sizeof(v4l2_control)},
    {VIDIOC_G_INPUT, sizeof(int)},
    {VIDIOC_ENUMSTD, sizeof(v4l2_standard)},
};
constexpr size_t kNumRequests = sizeof(kRequests) / sizeof(kRequests[0]);

class Input {
 public:
  Input(const uint8_t* data, size_t size) : data_(data), size_(size) {}
  bool empty() const { return size_ == 0; }
  uint8_t Byte() {
    if (size_ == 0) return 0;
    --size_;
    return *data_++;
  }
  // Up to `n` bytes into `out`, the rest zero.
  void Fill(void* out, size_t n) {
    std::memset(out, 0, n);
    const size_t take = n < size_ ? n : size_;
    if (take > 0) std::memcpy(out, data_, take);
    data_ += take;
    size_ -= take;
  }

 private:
  const uint8_t* data_;
  size_t size_;
};

struct Mapping {
  void* address;
  size_t length;
};

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  // A fresh emulation per input: no state carries over.
  auto v4l2 = EmulatedV4l2::Create();
  // Small frames keep the frames it renders while streaming cheap.
  if (!v4l2->AddDevice(iris::drivers::v4l2::WebcamSpec(
                           "/dev/video0", "sim:checkerboard?width=160&height=120&fx=110&fy=110"))
           .ok()) {
    std::abort();
  }
  Input input(data, size);
  std::vector<int> fds;
  std::vector<Mapping> mappings;
  // Non-blocking, so that DQBUF with nothing ready is EAGAIN, not a wait.
  fds.push_back(v4l2->Open("/dev/video0", O_RDWR | O_NONBLOCK));
  for (int step = 0; step < 64 && !input.empty(); ++step) {
    const uint8_t op = input.Byte();
    const int fd = fds[input.Byte() % fds.size()];
    switch (op % 8) {
      default: {  // an ioctl, most of the time
        const Request& request = kRequests[input.Byte() % kNumRequests];
        // Room for the largest argument; the request sees its own size.
        alignas(8) uint8_t arg[256];
        static_assert(sizeof(v4l2_format) <= sizeof(arg));
        input.Fill(arg, request.arg_size);
        v4l2->Ioctl(fd, request.code, arg);
        break;
      }
      case 5: {  // mmap of a buffer, at the offset QUERYBUF gives
        v4l2_buffer buffer{};
        buffer.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
        buffer.memory = V4L2_MEMORY_MMAP;
        buffer.index = input.Byte() % 8;
        if (v4l2->Ioctl(fd, VIDIOC_QUERYBUF, &buffer) != 0) break;
        const size_t length = buffer.length;
        void* address =
            v4l2->Mmap(nullptr, length, PROT_READ | PROT_WRITE, MAP_SHARED, fd, buffer.m.offset);
        if (address != MAP_FAILED) mappings.push_back({address, length});
        break;
      }
      case 6: {  // munmap, or open another handle
        if (!mappings.empty() && input.Byte() % 2 == 0) {
          const Mapping mapping = mappings.back();
          mappings.pop_back();
          v4l2->Munmap(mapping.address, mapping.length);
        } else if (fds.size() < 4) {
          fds.push_back(v4l2->Open("/dev/video0", O_RDWR | O_NONBLOCK));
        }
        break;
      }
      case 7: {  // unplug and replug
        if (input.Byte() % 2 == 0) {
          v4l2->Unplug("/dev/video0");
        } else {
          (void)v4l2->Replug("/dev/video0");
        }
        break;
      }
    }
  }
  for (const Mapping& mapping : mappings) v4l2->Munmap(mapping.address, mapping.length);
  for (int fd : fds) v4l2->Close(fd);
  if (v4l2->BadMunmaps() != 0) std::abort();  // only ever unmapped what was mapped
  return 0;
}
