// The emulated V4L2 device keeps the kernel's rules: the backend's tests are
// only as good as this oracle.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <linux/videodev2.h>
#include <sys/mman.h>

#include <cerrno>
#include <chrono>
#include <cstring>
#include <thread>

#include "iris/drivers/v4l2/testing/emulated_v4l2.h"

namespace iris::drivers::v4l2 {
namespace {

// errno of a failed call, 0 when it succeeded.
int Err(int result) { return result == 0 ? 0 : errno; }

class EmulatedDevice : public ::testing::Test {
 protected:
  void SetUp() override {
    ASSERT_TRUE(emulation_->AddDevice(WebcamSpec("/dev/video0")).ok());
    fd_ = emulation_->Open("/dev/video0", O_RDWR | O_NONBLOCK);
    ASSERT_GE(fd_, 0);
  }
  void TearDown() override {
    if (fd_ >= 0) emulation_->Close(fd_);
  }

  int Ioctl(unsigned long request, void* arg) { return Err(emulation_->Ioctl(fd_, request, arg)); }

  int RequestBuffers(uint32_t count, int fd = -1) {
    v4l2_requestbuffers req{};
    req.count = count;
    req.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    req.memory = V4L2_MEMORY_MMAP;
    return Err(emulation_->Ioctl(fd < 0 ? fd_ : fd, VIDIOC_REQBUFS, &req));
  }

  int Queue(uint32_t index) {
    v4l2_buffer b{};
    b.index = index;
    b.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    b.memory = V4L2_MEMORY_MMAP;
    return Ioctl(VIDIOC_QBUF, &b);
  }

  int Dequeue(v4l2_buffer* b) {
    *b = {};
    b->type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    b->memory = V4L2_MEMORY_MMAP;
    return Ioctl(VIDIOC_DQBUF, b);
  }

  int StreamOn() {
    int type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    return Ioctl(VIDIOC_STREAMON, &type);
  }

  std::shared_ptr<EmulatedV4l2> emulation_ = EmulatedV4l2::Create();
  int fd_ = -1;
};

TEST_F(EmulatedDevice, ReportsNodeCapsApartFromTheWholeDevicesCaps) {
  ASSERT_TRUE(emulation_->AddDevice(MetadataNodeSpec("/dev/video1")).ok());
  const int meta = emulation_->Open("/dev/video1", O_RDWR);
  ASSERT_GE(meta, 0);
  v4l2_capability cap{};
  ASSERT_EQ(Err(emulation_->Ioctl(meta, VIDIOC_QUERYCAP, &cap)), 0);
  EXPECT_TRUE(cap.capabilities & V4L2_CAP_VIDEO_CAPTURE);  // the device's, video included
  EXPECT_TRUE(cap.capabilities & V4L2_CAP_DEVICE_CAPS);
  EXPECT_FALSE(cap.device_caps & V4L2_CAP_VIDEO_CAPTURE);
  EXPECT_TRUE(cap.device_caps & V4L2_CAP_META_CAPTURE);
  emulation_->Close(meta);
}

TEST_F(EmulatedDevice, EnumeratesFormatsSizesAndIntervalsUntilEinval) {
  int formats = 0;
  for (v4l2_fmtdesc desc{};; ++desc.index) {
    desc.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    if (Ioctl(VIDIOC_ENUM_FMT, &desc) != 0) {
      EXPECT_EQ(errno, EINVAL);
      break;
    }
    ++formats;
  }
  EXPECT_EQ(formats, 9);
  v4l2_fmtdesc bad_type{};
  bad_type.type = V4L2_BUF_TYPE_VIDEO_OUTPUT;
  EXPECT_EQ(Ioctl(VIDIOC_ENUM_FMT, &bad_type), EINVAL);

  v4l2_frmsizeenum size{};
  size.pixel_format = V4L2_PIX_FMT_YUYV;
  size.index = 1;
  ASSERT_EQ(Ioctl(VIDIOC_ENUM_FRAMESIZES, &size), 0);
  EXPECT_EQ(size.type, V4L2_FRMSIZE_TYPE_DISCRETE);
  EXPECT_EQ(size.discrete.width, 320u);
  size.index = 2;
  EXPECT_EQ(Ioctl(VIDIOC_ENUM_FRAMESIZES, &size), EINVAL);

  v4l2_frmivalenum interval{};
  interval.pixel_format = V4L2_PIX_FMT_YUYV;
  interval.width = 640;
  interval.height = 480;
  ASSERT_EQ(Ioctl(VIDIOC_ENUM_FRAMEINTERVALS, &interval), 0);
  EXPECT_EQ(interval.discrete.numerator, 1u);
  EXPECT_EQ(interval.discrete.denominator, 30u);
  interval.width = 800;  // not a size it has
  EXPECT_EQ(Ioctl(VIDIOC_ENUM_FRAMEINTERVALS, &interval), EINVAL);
}

TEST_F(EmulatedDevice, SetFormatGrantsTheNearestInsteadOfFailing) {
  v4l2_format f{};
  f.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  f.fmt.pix.pixelformat = v4l2_fourcc('X', 'X', 'X', 'X');
  f.fmt.pix.width = 1000;
  f.fmt.pix.height = 700;
  ASSERT_EQ(Ioctl(VIDIOC_S_FMT, &f), 0);
  EXPECT_EQ(f.fmt.pix.pixelformat, V4L2_PIX_FMT_YUYV);  // the first format
  EXPECT_EQ(f.fmt.pix.width, 640u);
  EXPECT_EQ(f.fmt.pix.height, 480u);
  EXPECT_EQ(f.fmt.pix.bytesperline, 1280u);
  EXPECT_EQ(f.fmt.pix.field, uint32_t(V4L2_FIELD_NONE));
}

TEST_F(EmulatedDevice, QueueRulesFollowVideobuf2) {
  int type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  EXPECT_EQ(Ioctl(VIDIOC_STREAMON, &type), EINVAL) << "STREAMON before REQBUFS";
  v4l2_requestbuffers userptr{};
  userptr.count = 4;
  userptr.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  userptr.memory = V4L2_MEMORY_USERPTR;
  EXPECT_EQ(Ioctl(VIDIOC_REQBUFS, &userptr), EINVAL) << "only MMAP is emulated";

  ASSERT_EQ(RequestBuffers(3), 0);
  v4l2_format f{};
  f.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  ASSERT_EQ(Ioctl(VIDIOC_G_FMT, &f), 0);
  EXPECT_EQ(Ioctl(VIDIOC_S_FMT, &f), EBUSY) << "S_FMT with buffers allocated";

  ASSERT_EQ(Queue(0), 0);
  EXPECT_EQ(Queue(0), EINVAL) << "QBUF of a queued buffer";
  EXPECT_EQ(Queue(7), EINVAL) << "QBUF of a buffer that does not exist";
  v4l2_buffer b;
  EXPECT_EQ(Dequeue(&b), EINVAL) << "DQBUF when not streaming";

  const int other = emulation_->Open("/dev/video0", O_RDWR | O_NONBLOCK);
  EXPECT_EQ(RequestBuffers(2, other), EBUSY) << "another file handle owns the queue";
  emulation_->Close(other);

  ASSERT_EQ(StreamOn(), 0);
  EXPECT_EQ(RequestBuffers(2), EBUSY) << "REQBUFS while streaming";
  EXPECT_EQ(Ioctl(VIDIOC_S_FMT, &f), EBUSY) << "S_FMT while streaming";

  pollfd p{fd_, POLLIN, 0};
  ASSERT_EQ(emulation_->Poll(&p, 1, 5000), 1);
  EXPECT_TRUE(p.revents & POLLIN);
  ASSERT_EQ(Dequeue(&b), 0);
  EXPECT_EQ(b.index, 0u);
  EXPECT_EQ(b.sequence, 0u);
  EXPECT_EQ(b.bytesused, 640u * 480u * 2u);
  EXPECT_EQ(b.flags & V4L2_BUF_FLAG_TIMESTAMP_MASK, uint32_t(V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC));

  EXPECT_EQ(Ioctl(VIDIOC_STREAMOFF, &type), 0);
  p.revents = 0;
  ASSERT_EQ(emulation_->Poll(&p, 1, 0), 1);
  EXPECT_TRUE(p.revents & POLLERR) << "poll when not streaming";
  EXPECT_EQ(Queue(0), 0) << "STREAMOFF gave every buffer back";
}

TEST_F(EmulatedDevice, DequeueWithNothingReadyIsEagainForANonBlockingHandle) {
  ASSERT_EQ(RequestBuffers(2), 0);
  ASSERT_EQ(StreamOn(), 0);  // nothing queued: nothing will be filled
  v4l2_buffer b;
  EXPECT_EQ(Dequeue(&b), EAGAIN);
  pollfd p{fd_, POLLIN, 0};
  EXPECT_EQ(emulation_->Poll(&p, 1, 100), 0) << "poll times out";
  EXPECT_GE(emulation_->Queue("/dev/video0").frames_dropped, 1u);
}

TEST_F(EmulatedDevice, MmapNeedsASharedMappingAtAQueryBufOffset) {
  ASSERT_EQ(RequestBuffers(2), 0);
  v4l2_buffer b{};
  b.index = 1;
  b.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  b.memory = V4L2_MEMORY_MMAP;
  ASSERT_EQ(Ioctl(VIDIOC_QUERYBUF, &b), 0);
  EXPECT_EQ(emulation_->Mmap(nullptr, b.length, PROT_READ, MAP_PRIVATE, fd_, b.m.offset),
            MAP_FAILED);
  EXPECT_EQ(errno, EINVAL);
  EXPECT_EQ(emulation_->Mmap(nullptr, b.length, PROT_READ, MAP_SHARED, fd_, b.m.offset + 1),
            MAP_FAILED);
  void* data = emulation_->Mmap(nullptr, b.length, PROT_READ, MAP_SHARED, fd_, b.m.offset);
  ASSERT_NE(data, MAP_FAILED);
  EXPECT_TRUE(emulation_->IsInsideMapping(data, b.length));
  EXPECT_EQ(Err(emulation_->Munmap(data, b.length)), 0);
  EXPECT_EQ(Err(emulation_->Munmap(data, b.length)), EINVAL);
  EXPECT_EQ(emulation_->BadMunmaps(), 1);
}

TEST_F(EmulatedDevice, OrphanedBuffersStayReadableUntilUnmapped) {
  ASSERT_EQ(RequestBuffers(2), 0);
  v4l2_buffer b{};
  b.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  b.memory = V4L2_MEMORY_MMAP;
  ASSERT_EQ(Ioctl(VIDIOC_QUERYBUF, &b), 0);
  auto* data = static_cast<uint8_t*>(
      emulation_->Mmap(nullptr, b.length, PROT_READ, MAP_SHARED, fd_, b.m.offset));
  ASSERT_NE(data, MAP_FAILED);
  ASSERT_EQ(RequestBuffers(0), 0);  // orphans the mapped buffer, frees the queue
  EXPECT_EQ(emulation_->Queue("/dev/video0").buffers, 0);
  EXPECT_EQ(emulation_->Queue("/dev/video0").mapped, 1);
  volatile uint8_t first = data[0];  // still valid memory (ASan would tell)
  (void)first;
  const int other = emulation_->Open("/dev/video0", O_RDWR | O_NONBLOCK);
  EXPECT_EQ(RequestBuffers(2, other), 0) << "the queue is free for another file handle";
  emulation_->Close(other);
  EXPECT_EQ(Err(emulation_->Munmap(data, b.length)), 0);
}

TEST_F(EmulatedDevice, DropsFramesWithNoBufferQueuedAndTheSequenceShowsIt) {
  ASSERT_EQ(RequestBuffers(2), 0);
  ASSERT_EQ(Queue(0), 0);
  ASSERT_EQ(StreamOn(), 0);
  pollfd p{fd_, POLLIN, 0};
  ASSERT_EQ(emulation_->Poll(&p, 1, 5000), 1);
  // One buffer: frame 0 filled it; the frames due while it waits are dropped.
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  v4l2_buffer b;
  ASSERT_EQ(Dequeue(&b), 0);
  EXPECT_EQ(b.sequence, 0u);
  ASSERT_EQ(Queue(0), 0);
  ASSERT_EQ(emulation_->Poll(&p, 1, 2000), 1);
  ASSERT_EQ(Dequeue(&b), 0);
  EXPECT_GE(b.sequence, 4u);
  EXPECT_GE(emulation_->Queue("/dev/video0").frames_dropped, 3u);
}

TEST_F(EmulatedDevice, ControlsClampIntegersAndRejectSkippedMenuItems) {
  v4l2_control exposure{V4L2_CID_EXPOSURE_ABSOLUTE, 100000};
  ASSERT_EQ(Ioctl(VIDIOC_S_CTRL, &exposure), 0);
  EXPECT_EQ(exposure.value, 2047);
  v4l2_control focus{V4L2_CID_FOCUS_ABSOLUTE, 12};
  ASSERT_EQ(Ioctl(VIDIOC_S_CTRL, &focus), 0);
  EXPECT_EQ(focus.value, 10) << "rounded to the step of 5";
  v4l2_control mode{V4L2_CID_EXPOSURE_AUTO, V4L2_EXPOSURE_AUTO};
  EXPECT_EQ(Ioctl(VIDIOC_S_CTRL, &mode), EINVAL) << "a skipped menu item";
  mode.value = 7;
  EXPECT_EQ(Ioctl(VIDIOC_S_CTRL, &mode), ERANGE);
  v4l2_control unknown{V4L2_CID_HUE, 0};
  EXPECT_EQ(Ioctl(VIDIOC_G_CTRL, &unknown), EINVAL);

  v4l2_queryctrl q{};
  q.id = V4L2_CID_EXPOSURE_ABSOLUTE;
  ASSERT_EQ(Ioctl(VIDIOC_QUERYCTRL, &q), 0);
  EXPECT_TRUE(q.flags & V4L2_CTRL_FLAG_INACTIVE) << "exposure is automatic by default";
  int count = 0;
  for (q = {}, q.id = V4L2_CTRL_FLAG_NEXT_CTRL; Ioctl(VIDIOC_QUERYCTRL, &q) == 0;
       q.id |= V4L2_CTRL_FLAG_NEXT_CTRL) {
    ++count;
  }
  EXPECT_EQ(count, 5);
  EXPECT_EQ(Ioctl(VIDIOC_G_INPUT, &count), ENOTTY) << "an ioctl it does not implement";
}

TEST_F(EmulatedDevice, UnplugFailsIoctlsWithEnodevAndPollWithPollerr) {
  ASSERT_EQ(RequestBuffers(2), 0);
  ASSERT_EQ(Queue(0), 0);
  ASSERT_EQ(StreamOn(), 0);
  emulation_->Unplug("/dev/video0");
  v4l2_buffer b;
  EXPECT_EQ(Dequeue(&b), ENODEV);
  pollfd p{fd_, POLLIN, 0};
  ASSERT_EQ(emulation_->Poll(&p, 1, 0), 1);
  EXPECT_TRUE(p.revents & POLLERR);
  EXPECT_TRUE(p.revents & POLLHUP);
  EXPECT_EQ(emulation_->Open("/dev/video0", O_RDWR), -1);
  EXPECT_EQ(errno, ENOENT);
  EXPECT_TRUE(emulation_->ListDeviceNodes().empty());
  ASSERT_TRUE(emulation_->Replug("/dev/video0").ok());
  const int again = emulation_->Open("/dev/video0", O_RDWR);
  EXPECT_GE(again, 0);
  emulation_->Close(again);
  EXPECT_EQ(Dequeue(&b), ENODEV) << "the old handle stays dead";
}

TEST(EmulatedV4l2, AccessDeniedNodeFailsOpenWithEacces) {
  auto emulation = EmulatedV4l2::Create();
  ASSERT_TRUE(emulation->AddDevice(WebcamSpec("/dev/video0")).ok());
  emulation->SetAccessDenied("/dev/video0", true);
  EXPECT_EQ(emulation->Open("/dev/video0", O_RDWR), -1);
  EXPECT_EQ(errno, EACCES);
}

}  // namespace
}  // namespace iris::drivers::v4l2
