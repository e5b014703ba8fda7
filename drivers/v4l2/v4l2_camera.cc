#include "v4l2_camera.h"

#include <fmt/format.h>
#include <linux/videodev2.h>
#include <poll.h>

#include <algorithm>
#include <cerrno>
#include <climits>
#include <cmath>
#include <cstdio>
#include <limits>
#include <utility>

#include "absl/status/status.h"

namespace iris::drivers::v4l2::internal {
namespace {

namespace controls = drivers::controls;
using drivers::PixelFormat;
using Kind = MappedControl::Kind;

// V4L2_CID_EXPOSURE_ABSOLUTE counts units of 100 us.
constexpr double kExposureUnitUs = 100;
// Buffers that always stay queued with the driver, so that consumers holding
// frames cannot starve it (fewer when the driver grants very few).
constexpr int kReserveBuffers = 2;

constexpr std::string_view kDriverUnits = "driver units";
constexpr double kMinFps = 0.1;  // the frame_rate range of a driver that lists none
constexpr double kMaxFps = 1000;

int64_t TimevalNs(const timeval& tv) {
  return int64_t(tv.tv_sec) * 1'000'000'000 + int64_t(tv.tv_usec) * 1000;
}

double FpsOf(const v4l2_fract& interval) {
  if (interval.numerator == 0 || interval.denominator == 0) return 0;
  return double(interval.denominator) / double(interval.numerator);
}

// 1/fps seconds: whole rates exactly, others to a thousandth of a frame.
v4l2_fract IntervalFor(double fps) {
  if (fps == std::round(fps)) return {1, uint32_t(fps)};
  return {1000, uint32_t(std::lround(fps * 1000))};
}

// Milliseconds for poll(2) until `deadline_ns`, rounded up so that a poll
// that returns "nothing" has really waited out the deadline.
int PollTimeoutMs(int64_t deadline_ns) {
  const int64_t left_ns = deadline_ns - drivers::MonotonicNowNs();
  if (left_ns <= 0) return 0;
  return int(std::min<int64_t>((left_ns + 999'999) / 1'000'000, INT_MAX));
}

int64_t DeadlineNs(absl::Duration timeout) {
  const int64_t now = drivers::MonotonicNowNs();
  if (timeout <= absl::ZeroDuration()) return now;
  const int64_t limit = std::numeric_limits<int64_t>::max() - now;
  if (timeout >= absl::Nanoseconds(limit)) return std::numeric_limits<int64_t>::max();
  return now + absl::ToInt64Nanoseconds(timeout);
}

std::string Describe(PixelFormat format, int width, int height) {
  return fmt::format("{} {}x{}", drivers::PixelFormatName(format), width, height);
}

}  // namespace

// The driver buffers of one stream, from VIDIOC_REQBUFS until the last frame
// that points into them is gone. Frames hold the Stream (their deleter
// requeues the buffer while the stream is live); the Stream holds the
// mappings, and they the device node. Next and Stop belong to the grabber
// thread; Requeue runs on any thread.
class Stream : public std::enable_shared_from_this<Stream> {
 public:
  struct Layout {
    PixelFormat format = PixelFormat::kMono8;
    int width = 0;
    int height = 0;
    int stride = 0;          // bytes per row; 0 for MJPEG
    size_t image_bytes = 0;  // stride * height; MJPEG: the driver's sizeimage
  };

  // REQBUFS, QUERYBUF and mmap of every buffer, QBUF, STREAMON.
  static absl::StatusOr<std::shared_ptr<Stream>> Start(std::shared_ptr<const DeviceFd> device,
                                                       const Layout& layout, int buffers,
                                                       std::shared_ptr<drivers::BufferPool> pool,
                                                       std::shared_ptr<StreamCounters> counters) {
    v4l2_requestbuffers request{};
    request.count = uint32_t(buffers);
    request.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    request.memory = V4L2_MEMORY_MMAP;
    if (int err = device->Ioctl(VIDIOC_REQBUFS, &request); err != 0) {
      return device->IoctlError(err, "VIDIOC_REQBUFS");
    }
    std::shared_ptr<Stream> stream(
        new Stream(device, layout, std::move(pool), std::move(counters)));
    absl::Status status = stream->MapAndStream(request.count);
    if (!status.ok()) {
      stream->buffers_.clear();  // unmap first: then REQBUFS(0) frees on any kernel
      device->Ioctl(VIDIOC_STREAMOFF, &request.type);
      v4l2_requestbuffers none{};
      none.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
      none.memory = V4L2_MEMORY_MMAP;
      device->Ioctl(VIDIOC_REQBUFS, &none);
      return status;
    }
    return stream;
  }

  absl::StatusOr<drivers::Frame> Next(absl::Duration timeout) {
    const int64_t deadline_ns = DeadlineNs(timeout);
    while (true) {
      pollfd fd{device_->fd(), POLLIN, 0};
      const int ready = device_->syscalls().Poll(&fd, 1, PollTimeoutMs(deadline_ns));
      if (ready < 0) {
        const int poll_errno = errno;
        if (poll_errno == EINTR) continue;
        return ErrnoStatus(poll_errno, fmt::format("poll on {}", device_->path()));
      }
      if (ready == 0) {
        if (drivers::MonotonicNowNs() < deadline_ns) continue;
        return absl::DeadlineExceededError(fmt::format(
            "no frame from {} within {}", device_->path(), absl::FormatDuration(timeout)));
      }
      // POLLERR/POLLHUP too: DQBUF says why (ENODEV for a lost device).
      v4l2_buffer buffer{};
      buffer.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
      buffer.memory = V4L2_MEMORY_MMAP;
      const int err = device_->Ioctl(VIDIOC_DQBUF, &buffer);
      if (err == EAGAIN) {
        if (fd.revents & (POLLERR | POLLHUP | POLLNVAL)) {
          // Not streaming or no buffer queued; should not happen with the
          // reserve, and must not spin.
          return absl::InternalError(
              fmt::format("poll on {} reported an error (revents 0x{:x}) but no buffer is ready",
                          device_->path(), unsigned(fd.revents)));
        }
        continue;  // woken, but another reader was faster
      }
      if (err == ENODEV || err == ENXIO || err == EIO) {
        return absl::UnavailableError(
            fmt::format("V4L2 device {} was lost while streaming (VIDIOC_DQBUF: {}){}",
                        device_->path(), ErrnoText(err), err == EIO ? "" : "; was it unplugged?"));
      }
      if (err != 0) return device_->IoctlError(err, "VIDIOC_DQBUF");
      if (buffer.index >= buffers_.size()) {
        return absl::InternalError(fmt::format("{} dequeued buffer {} of {}", device_->path(),
                                               buffer.index, buffers_.size()));
      }
      const size_t used =
          layout_.format == PixelFormat::kMjpeg ? buffer.bytesused : layout_.image_bytes;
      const bool short_frame = layout_.format != PixelFormat::kMjpeg && buffer.bytesused != 0 &&
                               buffer.bytesused < layout_.image_bytes;
      if ((buffer.flags & V4L2_BUF_FLAG_ERROR) || used == 0 || short_frame ||
          used > buffers_[buffer.index].length()) {
        // A corrupt or truncated frame: give the buffer back and wait for the
        // next (the sequence gap shows the loss).
        ++counters_->buffers_rejected;
        std::lock_guard lock(mutex_);
        QueueLocked(buffer.index);
        continue;
      }
      return MakeFrame(buffer, used);
    }
  }

  // STREAMOFF and the release of the driver's queue. Frames still held keep
  // their pixels (the mapping lives on); their requeue is then a no-op.
  void Stop() {
    std::lock_guard lock(mutex_);
    if (!live_) return;
    live_ = false;
    int type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    device_->Ioctl(VIDIOC_STREAMOFF, &type);  // fails only for a lost device
    // With no frame out, unmap before REQBUFS(0), which then frees on any
    // kernel; with frames out, REQBUFS(0) orphans the still-mapped buffers
    // (V4L2_BUF_CAP_SUPPORTS_ORPHANED_BUFS, Linux 5.0) and frees the queue
    // for the next stream, the memory going at the last munmap.
    if (lent_count_ == 0) buffers_.clear();
    v4l2_requestbuffers none{};
    none.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    none.memory = V4L2_MEMORY_MMAP;
    device_->Ioctl(VIDIOC_REQBUFS, &none);
  }

 private:
  Stream(std::shared_ptr<const DeviceFd> device, const Layout& layout,
         std::shared_ptr<drivers::BufferPool> pool, std::shared_ptr<StreamCounters> counters)
      : device_(std::move(device)),
        layout_(layout),
        pool_(std::move(pool)),
        counters_(std::move(counters)) {}

  absl::Status MapAndStream(uint32_t count) {
    if (count < 2) {
      return absl::ResourceExhaustedError(
          fmt::format("{} granted {} buffers; streaming needs at least 2", device_->path(), count));
    }
    for (uint32_t index = 0; index < count; ++index) {
      v4l2_buffer buffer{};
      buffer.index = index;
      buffer.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
      buffer.memory = V4L2_MEMORY_MMAP;
      if (int err = device_->Ioctl(VIDIOC_QUERYBUF, &buffer); err != 0) {
        return device_->IoctlError(err, "VIDIOC_QUERYBUF");
      }
      if (layout_.format != PixelFormat::kMjpeg && buffer.length < layout_.image_bytes) {
        return absl::InternalError(fmt::format("{}: buffer {} has {} bytes, a {}x{} frame needs {}",
                                               device_->path(), index, buffer.length, layout_.width,
                                               layout_.height, layout_.image_bytes));
      }
      auto mapped = MappedBuffer::Map(device_, buffer.length, buffer.m.offset);
      if (!mapped.ok()) return mapped.status();
      buffers_.push_back(*std::move(mapped));
    }
    lent_.assign(count, false);
    reserve_ = std::min(kReserveBuffers, int(count) - 1);
    std::lock_guard lock(mutex_);
    for (uint32_t index = 0; index < count; ++index) {
      if (int err = QueueLocked(index); err != 0) return device_->IoctlError(err, "VIDIOC_QBUF");
    }
    int type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    if (int err = device_->Ioctl(VIDIOC_STREAMON, &type); err != 0) {
      return device_->IoctlError(err, "VIDIOC_STREAMON");
    }
    live_ = true;
    return absl::OkStatus();
  }

  int QueueLocked(uint32_t index) {
    v4l2_buffer buffer{};
    buffer.index = index;
    buffer.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    buffer.memory = V4L2_MEMORY_MMAP;
    return device_->Ioctl(VIDIOC_QBUF, &buffer);
  }

  // The last holder of a lent frame let go.
  void Requeue(uint32_t index) {
    std::lock_guard lock(mutex_);
    lent_[index] = false;
    --lent_count_;
    // A failure means the device is gone; the next Grab reports that.
    if (live_) QueueLocked(index);
  }

  uint64_t WidenSequence(uint32_t raw) {
    if (have_raw_ && raw < last_raw_ && last_raw_ - raw > 0x80000000u) {
      sequence_epoch_ += uint64_t(1) << 32;
    }
    have_raw_ = true;
    last_raw_ = raw;
    return sequence_epoch_ + raw;
  }

  absl::StatusOr<drivers::Frame> MakeFrame(const v4l2_buffer& buffer, size_t used) {
    const uint32_t index = buffer.index;
    const uint8_t* pixels = buffers_[index].data();
    bool lend;
    {
      std::lock_guard lock(mutex_);
      lend = lent_count_ + 1 <= int(buffers_.size()) - reserve_;
      if (lend) {
        lent_[index] = true;
        ++lent_count_;
      }
    }
    drivers::Frame frame;
    if (lend) {
      frame.width = layout_.width;
      frame.height = layout_.height;
      frame.stride = layout_.stride;
      frame.format = layout_.format;
      frame.size_bytes = used;
      frame.data = std::shared_ptr<const uint8_t>(
          pixels, [stream = shared_from_this(), index](const uint8_t*) { stream->Requeue(index); });
    } else {
      auto copy = drivers::Frame::FromBytes(layout_.width, layout_.height, layout_.format,
                                            {pixels, used}, layout_.stride, pool_.get());
      {
        std::lock_guard lock(mutex_);
        QueueLocked(index);
      }
      if (!copy.ok()) return copy.status();
      frame = *std::move(copy);
      ++counters_->frames_copied;
    }
    ++counters_->frames_delivered;
    frame.sequence = WidenSequence(buffer.sequence);
    frame.device_timestamp_ns = TimevalNs(buffer.timestamp);
    frame.host_timestamp_ns = drivers::MonotonicNowNs();
    return frame;
  }

  const std::shared_ptr<const DeviceFd> device_;
  const Layout layout_;
  const std::shared_ptr<drivers::BufferPool> pool_;
  const std::shared_ptr<StreamCounters> counters_;
  std::vector<MappedBuffer> buffers_;  // fixed while live; cleared by Stop with none lent
  int reserve_ = kReserveBuffers;

  std::mutex mutex_;  // guards what follows
  bool live_ = false;
  std::vector<bool> lent_;  // held by a frame
  int lent_count_ = 0;

  // The grabber thread's: v4l2_buffer.sequence is 32 bits.
  uint64_t sequence_epoch_ = 0;
  uint32_t last_raw_ = 0;
  bool have_raw_ = false;
};

absl::StatusOr<std::unique_ptr<V4l2Camera>> V4l2Camera::Open(std::shared_ptr<V4l2Syscalls> syscalls,
                                                             const std::string& path,
                                                             std::string uri,
                                                             StreamDefaults defaults,
                                                             V4l2Options options) {
  auto device = DeviceFd::Open(std::move(syscalls), path);
  if (!device.ok()) return device.status();
  auto caps = QueryCapabilities(**device);
  if (!caps.ok()) return caps.status();
  if (!IsStreamingCapture(*caps)) {
    return absl::InvalidArgumentError(fmt::format(
        "{} ('{}') is {}; Iris streams from video capture nodes ('v4l2-ctl --list-devices' "
        "lists the nodes of each camera)",
        path, caps->card, DescribeNodeKind(caps->node_caps)));
  }
  auto offers = EnumerateFormats(**device);
  if (!offers.ok()) return offers.status();
  drivers::CameraInfo info;
  info.uri = std::move(uri);
  info.backend = std::string(kScheme);
  info.model = caps->card;
  info.serial = caps->bus_info;
  info.formats = Descriptors(*offers);
  std::unique_ptr<V4l2Camera> camera(new V4l2Camera(
      *std::move(device), std::move(info), *std::move(offers), defaults, std::move(options)));
  camera->ProbeControls();
  return camera;
}

V4l2Camera::V4l2Camera(std::shared_ptr<DeviceFd> device, drivers::CameraInfo info,
                       std::vector<FormatOffer> offers, StreamDefaults defaults,
                       V4l2Options options)
    : device_(std::move(device)),
      info_(std::move(info)),
      offers_(std::move(offers)),
      defaults_(defaults),
      options_(std::move(options)),
      pool_(drivers::BufferPool::Create(4)),
      counters_(std::make_shared<StreamCounters>()) {}

V4l2Camera::~V4l2Camera() { Stop(); }

void V4l2Camera::Log(const std::string& message) const {
  if (options_.log) {
    options_.log(message);
  } else {
    std::fprintf(stderr, "iris v4l2: %s\n", message.c_str());
  }
}

void V4l2Camera::ProbeControls() {
  auto query = [this](uint32_t cid) -> std::optional<v4l2_queryctrl> {
    v4l2_queryctrl q{};
    q.id = cid;
    if (device_->Ioctl(VIDIOC_QUERYCTRL, &q) != 0) return std::nullopt;
    if (q.flags & V4L2_CTRL_FLAG_DISABLED) return std::nullopt;
    return q;
  };
  auto scalar = [](Kind kind, std::string_view name, const v4l2_queryctrl& q, double scale,
                   std::string_view unit) {
    MappedControl c{kind,
                    {std::string(name), q.minimum * scale, q.maximum * scale, q.step * scale,
                     q.default_value * scale, std::string(unit)},
                    q.id,
                    q.minimum,
                    q.maximum};
    return c;
  };
  std::vector<MappedControl> found;
  if (auto q = query(V4L2_CID_EXPOSURE_ABSOLUTE)) {
    found.push_back(scalar(Kind::kExposureUs, controls::kExposureUs, *q, kExposureUnitUs, "us"));
  }
  if (auto q = query(V4L2_CID_EXPOSURE_AUTO); q && q->type == V4L2_CTRL_TYPE_MENU) {
    auto has_item = [&](int32_t item) {
      if (item < q->minimum || item > q->maximum) return false;
      v4l2_querymenu menu{};
      menu.id = q->id;
      menu.index = uint32_t(item);
      return device_->Ioctl(VIDIOC_QUERYMENU, &menu) == 0;
    };
    std::optional<int32_t> auto_item;
    for (int32_t item :
         {V4L2_EXPOSURE_AUTO, V4L2_EXPOSURE_APERTURE_PRIORITY, V4L2_EXPOSURE_SHUTTER_PRIORITY}) {
      if (!auto_item && has_item(item)) auto_item = item;
    }
    if (auto_item && has_item(V4L2_EXPOSURE_MANUAL)) {
      MappedControl c{Kind::kAutoExposure,
                      {std::string(controls::kAutoExposure), 0, 1, 1,
                       q->default_value == V4L2_EXPOSURE_MANUAL ? 0.0 : 1.0, ""},
                      q->id,
                      q->minimum,
                      q->maximum,
                      *auto_item};
      found.push_back(c);
    }
  }
  if (auto q = query(V4L2_CID_GAIN)) {
    found.push_back(scalar(Kind::kGain, kGain, *q, 1, kDriverUnits));
  }
  v4l2_streamparm parm{};
  parm.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  if (device_->Ioctl(VIDIOC_G_PARM, &parm) == 0 &&
      (parm.parm.capture.capability & V4L2_CAP_TIMEPERFRAME)) {
    const double fps = FpsOf(parm.parm.capture.timeperframe);
    found.push_back(
        {Kind::kFrameRate, {std::string(controls::kFrameRate), fps, fps, 0, fps, "fps"}});
  }
  if (auto q = query(V4L2_CID_FOCUS_AUTO)) {
    MappedControl c{Kind::kAutoFocus,
                    {std::string(controls::kAutoFocus), 0, 1, 1, q->default_value ? 1.0 : 0.0, ""},
                    q->id,
                    0,
                    1};
    found.push_back(c);
  }
  if (auto q = query(V4L2_CID_FOCUS_ABSOLUTE)) {
    found.push_back(scalar(Kind::kFocus, controls::kFocus, *q, 1, kDriverUnits));
  }
  {
    std::lock_guard lock(mutex_);
    controls_ = std::move(found);
  }
  v4l2_format format{};
  format.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  if (device_->Ioctl(VIDIOC_G_FMT, &format) == 0) {
    UpdateFrameRateRange(format.fmt.pix.pixelformat, int(format.fmt.pix.width),
                         int(format.fmt.pix.height));
    std::lock_guard lock(mutex_);
    if (auto pixel_format = PixelFormatOf(format.fmt.pix.pixelformat)) {
      active_.format = *pixel_format;
    }
    active_.width = int(format.fmt.pix.width);
    active_.height = int(format.fmt.pix.height);
    if (parm.parm.capture.capability & V4L2_CAP_TIMEPERFRAME) {
      active_.fps = FpsOf(parm.parm.capture.timeperframe);
    }
  }
}

void V4l2Camera::UpdateFrameRateRange(uint32_t fourcc, int width, int height) {
  // A driver that lists no intervals still rounds what it is given.
  const auto rates =
      FrameRateRange(*device_, fourcc, width, height).value_or(std::make_pair(kMinFps, kMaxFps));
  std::lock_guard lock(mutex_);
  for (MappedControl& c : controls_) {
    if (c.kind != Kind::kFrameRate) continue;
    c.info.min = rates.first;
    c.info.max = rates.second;
  }
}

const MappedControl* V4l2Camera::Find(std::string_view name) const {
  for (const MappedControl& c : controls_)
    if (c.info.name == name) return &c;
  return nullptr;
}

absl::StatusOr<const MappedControl*> V4l2Camera::FindOrError(std::string_view name) const {
  if (const MappedControl* found = Find(name)) return found;
  std::vector<drivers::ControlInfo> infos;
  for (const MappedControl& c : controls_) infos.push_back(c.info);
  return drivers::UnknownControlError(name, infos);
}

absl::Status V4l2Camera::Start(const drivers::StreamConfig& config) {
  Stop();
  if (absl::Status status = Negotiate(config); !status.ok()) return status;
  Stream::Layout layout;
  {
    std::lock_guard lock(mutex_);
    layout.format = *active_.format;
    layout.width = active_.width;
    layout.height = active_.height;
  }
  // The granted layout, as the driver reports it.
  v4l2_format format{};
  format.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  if (int err = device_->Ioctl(VIDIOC_G_FMT, &format); err != 0) {
    return device_->IoctlError(err, "VIDIOC_G_FMT");
  }
  const int packed = drivers::PackedStride(layout.format, layout.width);
  if (layout.format == PixelFormat::kMjpeg) {
    layout.stride = 0;
    layout.image_bytes = format.fmt.pix.sizeimage;
  } else {
    layout.stride = format.fmt.pix.bytesperline == 0 ? packed : int(format.fmt.pix.bytesperline);
    if (layout.stride < packed) {
      return absl::InternalError(
          fmt::format("{} reports {} bytes per row for {}; a row needs {}", device_->path(),
                      layout.stride, Describe(layout.format, layout.width, layout.height), packed));
    }
    layout.image_bytes = size_t(layout.stride) * size_t(layout.height);
  }
  auto stream = Stream::Start(device_, layout, defaults_.buffers, pool_, counters_);
  if (!stream.ok()) return stream.status();
  stream_ = *std::move(stream);
  return absl::OkStatus();
}

absl::Status V4l2Camera::Negotiate(const drivers::StreamConfig& config) {
  v4l2_format current{};
  current.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  if (int err = device_->Ioctl(VIDIOC_G_FMT, &current); err != 0) {
    return device_->IoctlError(err, "VIDIOC_G_FMT");
  }
  const std::optional<PixelFormat> wanted = config.format ? config.format : defaults_.format;
  uint32_t fourcc = 0;
  if (wanted) {
    for (uint32_t candidate : FourccsOf(*wanted)) {
      for (const FormatOffer& offer : offers_)
        if (fourcc == 0 && offer.fourcc == candidate) fourcc = candidate;
    }
    if (fourcc == 0) {
      return absl::InvalidArgumentError(
          fmt::format("{} does not offer format {}; it offers {}", device_->path(),
                      drivers::PixelFormatName(*wanted), DescribeOffers(offers_)));
    }
  } else {
    fourcc = current.fmt.pix.pixelformat;
    if (!PixelFormatOf(fourcc)) {
      fourcc = 0;
      for (const FormatOffer& offer : offers_)
        if (fourcc == 0 && offer.format) fourcc = offer.fourcc;
      if (fourcc == 0) {
        return absl::InvalidArgumentError(
            fmt::format("{} offers no format Iris can read; it offers {}", device_->path(),
                        DescribeOffers(offers_)));
      }
    }
  }
  const int width = config.width > 0      ? config.width
                    : defaults_.width > 0 ? defaults_.width
                                          : int(current.fmt.pix.width);
  const int height = config.height > 0      ? config.height
                     : defaults_.height > 0 ? defaults_.height
                                            : int(current.fmt.pix.height);

  v4l2_format format = current;
  format.fmt.pix.pixelformat = fourcc;
  format.fmt.pix.width = uint32_t(width);
  format.fmt.pix.height = uint32_t(height);
  format.fmt.pix.field = V4L2_FIELD_NONE;
  format.fmt.pix.bytesperline = 0;  // the driver's choice
  format.fmt.pix.sizeimage = 0;
  if (int err = device_->Ioctl(VIDIOC_S_FMT, &format); err != 0) {
    return device_->IoctlError(err, "VIDIOC_S_FMT");
  }
  const v4l2_pix_format& granted = format.fmt.pix;
  const std::optional<PixelFormat> granted_format = PixelFormatOf(granted.pixelformat);
  const PixelFormat asked_format = *PixelFormatOf(fourcc);
  if (!granted_format) {
    return absl::InvalidArgumentError(fmt::format(
        "asked {} for {} {}x{}, its driver chose {} instead, which Iris cannot read",
        device_->path(), FourccText(fourcc), width, height, FourccText(granted.pixelformat)));
  }
  if (granted.field != V4L2_FIELD_NONE && granted.field != V4L2_FIELD_ANY) {
    return absl::UnimplementedError(fmt::format(
        "{} delivers interlaced fields (v4l2_field {}); Iris reads progressive frames only",
        device_->path(), granted.field));
  }
  if (*granted_format != asked_format || int(granted.width) != width ||
      int(granted.height) != height) {
    Log(fmt::format("{}: asked for {}, the driver granted {}", device_->path(),
                    Describe(asked_format, width, height),
                    Describe(*granted_format, int(granted.width), int(granted.height))));
  }
  UpdateFrameRateRange(granted.pixelformat, int(granted.width), int(granted.height));

  bool has_frame_rate;
  {
    std::lock_guard lock(mutex_);
    active_.format = *granted_format;
    active_.width = int(granted.width);
    active_.height = int(granted.height);
    has_frame_rate = Find(controls::kFrameRate) != nullptr;
  }
  const double fps = config.fps > 0 ? config.fps : defaults_.fps;
  if (fps > 0 && !has_frame_rate) {
    Log(
        fmt::format("{} has no frame rate control (no V4L2_CAP_TIMEPERFRAME); it streams at "
                    "its own rate, not {} fps",
                    device_->path(), fps));
  } else if (fps > 0) {
    if (absl::Status status = WriteFrameRate(fps); !status.ok()) return status;
  } else if (has_frame_rate) {
    auto now = ReadFrameRate();  // S_FMT may have changed it
    std::lock_guard lock(mutex_);
    active_.fps = now.ok() ? *now : 0;
  }
  return absl::OkStatus();
}

drivers::StreamConfig V4l2Camera::ActiveConfig() const {
  std::lock_guard lock(mutex_);
  return active_;
}

absl::StatusOr<drivers::Frame> V4l2Camera::Grab(absl::Duration timeout) {
  if (stream_ == nullptr) {
    return absl::FailedPreconditionError(
        fmt::format("Grab() on {} before Start()", device_->path()));
  }
  return stream_->Next(timeout);
}

void V4l2Camera::Stop() {
  if (stream_ == nullptr) return;
  stream_->Stop();
  stream_.reset();
}

std::map<std::string, uint64_t> V4l2Camera::Statistics() const {
  return {{"frames_delivered", counters_->frames_delivered.load()},
          {"frames_copied", counters_->frames_copied.load()},
          {"buffers_rejected", counters_->buffers_rejected.load()}};
}

std::vector<drivers::ControlInfo> V4l2Camera::Controls() const {
  std::lock_guard lock(mutex_);
  std::vector<drivers::ControlInfo> infos;
  for (const MappedControl& c : controls_) infos.push_back(c.info);
  return infos;
}

absl::StatusOr<int32_t> V4l2Camera::ReadDevice(uint32_t cid, std::string_view name) const {
  v4l2_control control{};
  control.id = cid;
  if (int err = device_->Ioctl(VIDIOC_G_CTRL, &control); err != 0) {
    return device_->IoctlError(err, fmt::format("VIDIOC_G_CTRL ({})", name));
  }
  return control.value;
}

absl::Status V4l2Camera::WriteDevice(uint32_t cid, int32_t value, std::string_view name) {
  v4l2_control control{};
  control.id = cid;
  control.value = value;
  const int err = device_->Ioctl(VIDIOC_S_CTRL, &control);
  if (err == 0) return absl::OkStatus();
  const std::string what = fmt::format("setting {} (driver value {}) on {}: {}", name, value,
                                       device_->path(), ErrnoText(err));
  switch (err) {
    case EACCES:
      return absl::FailedPreconditionError(
          fmt::format("{}; the control is read-only or not settable now", what));
    case EBUSY:
      return absl::FailedPreconditionError(
          fmt::format("{}; the driver cannot change it now (while streaming?)", what));
    case ERANGE:
    case EINVAL:
      return absl::OutOfRangeError(what);
    default:
      return device_->IoctlError(err, fmt::format("VIDIOC_S_CTRL ({})", name));
  }
}

absl::StatusOr<double> V4l2Camera::ReadFrameRate() const {
  v4l2_streamparm parm{};
  parm.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  if (int err = device_->Ioctl(VIDIOC_G_PARM, &parm); err != 0) {
    return device_->IoctlError(err, "VIDIOC_G_PARM");
  }
  return FpsOf(parm.parm.capture.timeperframe);
}

absl::Status V4l2Camera::WriteFrameRate(double fps) {
  v4l2_streamparm parm{};
  parm.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  if (int err = device_->Ioctl(VIDIOC_G_PARM, &parm); err != 0) {
    return device_->IoctlError(err, "VIDIOC_G_PARM");
  }
  parm.parm.capture.timeperframe = IntervalFor(fps);
  if (int err = device_->Ioctl(VIDIOC_S_PARM, &parm); err != 0) {
    if (err == EBUSY) {
      return absl::FailedPreconditionError(
          fmt::format("{} cannot change its frame rate while streaming; Stop() and Start() with "
                      "StreamConfig::fps = {}",
                      device_->path(), fps));
    }
    return device_->IoctlError(err, "VIDIOC_S_PARM");
  }
  const double granted = FpsOf(parm.parm.capture.timeperframe);
  if (std::abs(granted - fps) > 0.005 * fps) {
    Log(fmt::format("{}: asked for {} fps, the driver granted {:.4g} fps", device_->path(), fps,
                    granted));
  }
  std::lock_guard lock(mutex_);
  active_.fps = granted;
  return absl::OkStatus();
}

absl::StatusOr<double> V4l2Camera::GetControl(std::string_view name) const {
  MappedControl control;
  {
    std::lock_guard lock(mutex_);
    absl::StatusOr<const MappedControl*> found = FindOrError(name);
    if (!found.ok()) return found.status();
    control = **found;
  }
  if (control.kind == Kind::kFrameRate) return ReadFrameRate();
  auto value = ReadDevice(control.cid, name);
  if (!value.ok()) return value.status();
  switch (control.kind) {
    case Kind::kExposureUs:
      return *value * kExposureUnitUs;
    case Kind::kAutoExposure:
      return *value == V4L2_EXPOSURE_MANUAL ? 0.0 : 1.0;
    case Kind::kAutoFocus:
      return *value != 0 ? 1.0 : 0.0;
    default:
      return double(*value);
  }
}

absl::Status V4l2Camera::SetControl(std::string_view name, double value) {
  MappedControl control;
  std::optional<MappedControl> auto_exposure, auto_focus;
  {
    std::lock_guard lock(mutex_);
    absl::StatusOr<const MappedControl*> found = FindOrError(name);
    if (!found.ok()) return found.status();
    control = **found;
    if (const MappedControl* c = Find(controls::kAutoExposure)) auto_exposure = *c;
    if (const MappedControl* c = Find(controls::kAutoFocus)) auto_focus = *c;
  }
  if (absl::Status status = drivers::CheckControlRange(control.info, value); !status.ok()) {
    return status;
  }
  // The manual value of a control in auto mode is ignored by the driver (or
  // refused): say so rather than pretend it took.
  auto require_manual = [&](const std::optional<MappedControl>& mode) -> absl::Status {
    if (!mode) return absl::OkStatus();
    auto on = GetControl(mode->info.name);
    if (!on.ok()) return on.status();
    if (*on == 0) return absl::OkStatus();
    return absl::FailedPreconditionError(
        fmt::format("{} on {} has no effect while {} = 1; set {} to 0 first", name, device_->path(),
                    mode->info.name, mode->info.name));
  };
  auto device_value = [&](double scale) {
    return std::clamp<int32_t>(int32_t(std::lround(value / scale)), control.device_min,
                               control.device_max);
  };
  switch (control.kind) {
    case Kind::kAutoExposure:
    case Kind::kAutoFocus:
      if (value != 0 && value != 1) {
        return absl::OutOfRangeError(
            fmt::format("control {} = {}: expected 0 or 1", control.info.name, value));
      }
      break;
    default:
      break;
  }
  switch (control.kind) {
    case Kind::kExposureUs:
      if (absl::Status status = require_manual(auto_exposure); !status.ok()) return status;
      return WriteDevice(control.cid, device_value(kExposureUnitUs), name);
    case Kind::kAutoExposure:
      return WriteDevice(control.cid, value == 1 ? control.auto_item : V4L2_EXPOSURE_MANUAL, name);
    case Kind::kGain:
      return WriteDevice(control.cid, device_value(1), name);
    case Kind::kFrameRate:
      return WriteFrameRate(value);
    case Kind::kAutoFocus:
      return WriteDevice(control.cid, value == 1 ? 1 : 0, name);
    case Kind::kFocus:
      if (absl::Status status = require_manual(auto_focus); !status.ok()) return status;
      return WriteDevice(control.cid, device_value(1), name);
  }
  return absl::InternalError("unhandled control kind");
}

}  // namespace iris::drivers::v4l2::internal
