// What a client asked a frame to look like (iris.v1.FrameOptions), checked
// once per call, and the work that turns a camera frame into an
// iris.v1.Frame message: conversion, scaling, PNG/JPEG encoding. Streams do
// it through EncodedFrames, once per frame for all that ask the same.
#pragma once

#include <array>
#include <optional>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "iris/drivers/frame.h"
#include "iris/v1/camera.pb.h"

namespace iris::service {

// FrameOptions after validation, with the defaults filled in.
struct FrameSpec {
  bool undistort = false;
  double balance = 0;                          // 0..1
  v1::Encoding encoding = v1::ENCODING_RAW;    // RAW, PNG or JPEG
  int jpeg_quality = 90;                       // 1..100
  double scale = 1;                            // 0 < scale <= 1
  std::optional<drivers::PixelFormat> format;  // kMono8 or kBgr8; nullopt: as the camera
};

// InvalidArgument naming the option, its value and what is accepted.
absl::StatusOr<FrameSpec> ParseFrameOptions(const v1::FrameOptions& options);

// The size frames of a `width` x `height` camera are sent at (each side
// rounded, at least 1).
std::array<int, 2> OutputSize(const FrameSpec& spec, int width, int height);

// The packed format processing uses for a camera frame of `camera_format`:
// the requested one, else kMono8 for grey cameras and kBgr8 for colour ones.
drivers::PixelFormat ProcessingFormat(const FrameSpec& spec, drivers::PixelFormat camera_format);

// A raw camera frame made ready to encode: converted and scaled as `spec`
// says, or the frame itself (shared, no copy) when RAW needs neither.
absl::StatusOr<drivers::Frame> PrepareFrame(const drivers::Frame& frame, const FrameSpec& spec);

// Fills `out` with `frame` (already prepared) in spec.encoding: pixels,
// size, format, sequence and timestamps. Leaves dropped_before,
// sent_timestamp_ns and the undistortion fields to the caller.
absl::Status EncodeFrame(const drivers::Frame& frame, const FrameSpec& spec, v1::Frame* out);

}  // namespace iris::service
