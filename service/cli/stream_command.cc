// iris stream: frames of one camera of an irisd, over gRPC, saved as files
// or counted live (rate, drops, latency) with a summary.
#include <fmt/format.h>
#include <grpcpp/client_context.h>
#include <signal.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <atomic>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>
#include <opencv2/imgcodecs.hpp>
#include <optional>
#include <thread>
#include <vector>

#include "commands.h"
#include "iris/cli/client.h"
#include "iris/drivers/convert.h"
#include "iris/drivers/frame.h"
#include "iris/v1/camera.grpc.pb.h"

namespace iris::cli {
namespace {

using Clock = std::chrono::steady_clock;

struct StreamOptions {
  ClientOptions client;
  std::string camera_id;
  bool undistort = false;
  double balance = 0;
  int count = 0;  // 0: until Ctrl-C
  std::string out_dir;
  std::string encoding = "raw";
  double max_fps = 0;
  double scale = 1;
};

// Ctrl-C (or SIGTERM) cancels the call, so that the summary is still printed.
// The signals are blocked in every thread (gRPC's included, which inherit the
// mask) and taken by one watcher.
class CancelOnSignal {
 public:
  explicit CancelOnSignal(grpc::ClientContext* context) {
    sigemptyset(&signals_);
    sigaddset(&signals_, SIGINT);
    sigaddset(&signals_, SIGTERM);
    pthread_sigmask(SIG_BLOCK, &signals_, &previous_);
    watcher_ = std::thread([this, context] {
      const timespec poll{0, 100'000'000};
      while (!done_) {
        if (sigtimedwait(&signals_, nullptr, &poll) > 0) {
          interrupted_ = true;
          context->TryCancel();
          return;
        }
      }
    });
  }
  ~CancelOnSignal() {
    done_ = true;
    watcher_.join();
    pthread_sigmask(SIG_SETMASK, &previous_, nullptr);
  }
  bool interrupted() const { return interrupted_; }

 private:
  sigset_t signals_;
  sigset_t previous_;
  std::atomic<bool> done_{false};
  std::atomic<bool> interrupted_{false};
  std::thread watcher_;
};

std::string LowerFormatName(v1::PixelFormat format) {
  std::string name = v1::PixelFormat_Name(format);
  if (name.rfind("PIXEL_FORMAT_", 0) == 0) name = name.substr(13);
  for (char& c : name) c = char(std::tolower(static_cast<unsigned char>(c)));
  return name;
}

std::optional<drivers::PixelFormat> DriverFormat(v1::PixelFormat format) {
  auto parsed = drivers::ParsePixelFormat(LowerFormatName(format));
  if (!parsed.ok()) return std::nullopt;
  return *parsed;
}

// RAW frames become PNG (grey, 16-bit grey or BGR); PNG and JPEG frames are
// written as received.
absl::Status SaveFrame(const v1::Frame& frame, const std::string& stem) {
  if (frame.encoding() == v1::ENCODING_PNG || frame.encoding() == v1::ENCODING_JPEG) {
    const std::string path = stem + (frame.encoding() == v1::ENCODING_PNG ? ".png" : ".jpg");
    std::ofstream out(path, std::ios::binary);
    out.write(frame.data().data(), std::streamsize(frame.data().size()));
    if (!out) return absl::InternalError(fmt::format("could not write {}", path));
    return absl::OkStatus();
  }
  const std::optional<drivers::PixelFormat> format = DriverFormat(frame.pixel_format());
  if (!format) {
    return absl::InvalidArgumentError(
        fmt::format("frame {} has pixel format {}", frame.sequence(), int(frame.pixel_format())));
  }
  const auto* bytes = reinterpret_cast<const uint8_t*>(frame.data().data());
  auto image = drivers::Frame::FromBytes(frame.width(), frame.height(), *format,
                                         {bytes, frame.data().size()}, frame.stride());
  if (!image.ok()) return image.status();
  if (image->format != drivers::PixelFormat::kMono8 &&
      image->format != drivers::PixelFormat::kMono16) {
    auto bgr = drivers::ToBgr8(*image);
    if (!bgr.ok()) return bgr.status();
    image = *bgr;
  }
  const int type = image->format == drivers::PixelFormat::kMono16  ? CV_16UC1
                   : image->format == drivers::PixelFormat::kMono8 ? CV_8UC1
                                                                   : CV_8UC3;
  const cv::Mat mat(image->height, image->width, type, const_cast<uint8_t*>(image->data.get()),
                    size_t(image->stride));
  const std::string path = stem + ".png";
  if (!cv::imwrite(path, mat)) return absl::InternalError(fmt::format("could not write {}", path));
  return absl::OkStatus();
}

double Percentile(std::vector<double> values, double p) {
  if (values.empty()) return 0;
  const size_t k = std::min(values.size() - 1, size_t(p * double(values.size() - 1) + 0.5));
  std::nth_element(values.begin(), values.begin() + std::ptrdiff_t(k), values.end());
  return values[k];
}

// What the frames received so far say: counts, gaps and latencies.
struct StreamStats {
  uint64_t frames = 0, dropped = 0, missed = 0, bytes = 0;
  std::optional<uint64_t> last_sequence;
  std::vector<double> latencies_ms;
  int width = 0, height = 0;
  Clock::time_point first_frame;

  // Counts `frame`, which reached this process at `received_ns` (CLOCK_MONOTONIC).
  void Add(const v1::Frame& frame, int64_t received_ns) {
    if (frames == 0) first_frame = Clock::now();
    ++frames;
    bytes += frame.data().size();
    dropped += frame.dropped_before();
    // Gaps the stream did not drop were lost at the camera; a reopened
    // camera numbers afresh.
    if (last_sequence && frame.sequence() > *last_sequence + 1) {
      const uint64_t gap = frame.sequence() - *last_sequence - 1;
      missed += gap > frame.dropped_before() ? gap - frame.dropped_before() : 0;
    }
    last_sequence = frame.sequence();
    latencies_ms.push_back(double(received_ns - frame.host_timestamp_ns()) / 1e6);
    width = frame.width();
    height = frame.height();
  }
};

v1::StreamFramesRequest MakeRequest(const StreamOptions& options) {
  static const std::map<std::string, v1::Encoding> kEncodings = {
      {"raw", v1::ENCODING_RAW}, {"png", v1::ENCODING_PNG}, {"jpeg", v1::ENCODING_JPEG}};
  v1::StreamFramesRequest request;
  request.set_camera_id(options.camera_id);
  request.set_max_fps(options.max_fps);
  v1::FrameOptions* frame_options = request.mutable_options();
  frame_options->set_undistort(options.undistort);
  frame_options->set_balance(options.balance);
  frame_options->set_encoding(kEncodings.at(options.encoding));
  frame_options->set_scale(options.scale);
  return request;
}

// One line on stderr, rewritten in place on a terminal.
void PrintProgress(const StreamOptions& options, const StreamStats& stats, Clock::time_point now,
                   bool interactive) {
  const double seconds = std::chrono::duration<double>(now - stats.first_frame).count();
  const std::string progress =
      fmt::format("[{}{}] {:.1f} fps, {} dropped, {} missed at the camera, latency {:.2f} ms",
                  stats.frames, options.count ? fmt::format("/{}", options.count) : "",
                  seconds > 0 ? double(stats.frames - 1) / seconds : 0.0, stats.dropped,
                  stats.missed, stats.latencies_ms.back());
  std::cerr << (interactive ? "\r" : "") << progress << (interactive ? "" : "\n") << std::flush;
}

void PrintSummary(const StreamOptions& options, const StreamStats& stats, Clock::time_point end) {
  const double seconds =
      stats.frames > 1 ? std::chrono::duration<double>(end - stats.first_frame).count() : 0.0;
  const std::vector<double>& latencies = stats.latencies_ms;
  std::cout << fmt::format(
      "camera   {} on {}\n"
      "frames   {} ({}x{}, {}{}), {:.1f} MB{}\n"
      "rate     {:.1f} fps over {:.2f} s\n"
      "drops    {} by the stream (slow client or --max-fps), {} at the camera\n"
      "latency  median {:.2f} ms, 95% {:.2f} ms, max {:.2f} ms (camera to this process; same "
      "host only)\n",
      options.camera_id, options.client.server, stats.frames, stats.width, stats.height,
      options.encoding, options.undistort ? ", undistorted" : "", double(stats.bytes) / 1e6,
      options.out_dir.empty() ? "" : fmt::format(", saved to {}", options.out_dir),
      seconds > 0 ? double(stats.frames - 1) / seconds : 0.0, seconds, stats.dropped, stats.missed,
      Percentile(latencies, 0.5), Percentile(latencies, 0.95),
      latencies.empty() ? 0.0 : *std::max_element(latencies.begin(), latencies.end()));
}

int RunStream(const StreamOptions& options) {
  if (!options.out_dir.empty()) {
    std::error_code ec;
    std::filesystem::create_directories(options.out_dir, ec);
    if (ec) {
      std::cerr << fmt::format("iris stream: cannot create {}: {}\n", options.out_dir,
                               ec.message());
      return 2;
    }
  }
  auto channel = MakeChannel(options.client);
  if (channel == nullptr) return 2;
  auto stub = v1::CameraService::NewStub(channel);

  grpc::ClientContext context;
  CancelOnSignal cancel_on_signal(&context);
  auto reader = stub->StreamFrames(&context, MakeRequest(options));

  const bool interactive = isatty(STDERR_FILENO);
  Clock::time_point last_report = Clock::now();
  StreamStats stats;
  v1::Frame frame;
  while ((options.count == 0 || stats.frames < uint64_t(options.count)) && reader->Read(&frame)) {
    stats.Add(frame, drivers::MonotonicNowNs());
    if (!options.out_dir.empty()) {
      const std::string stem = fmt::format("{}/frame_{:06d}", options.out_dir, stats.frames - 1);
      if (auto s = SaveFrame(frame, stem); !s.ok()) {
        std::cerr << fmt::format("\niris stream: {}\n", std::string(s.message()));
        context.TryCancel();
        return 1;
      }
    }
    const Clock::time_point now = Clock::now();
    if (now - last_report >= std::chrono::milliseconds(interactive ? 250 : 1000)) {
      last_report = now;
      PrintProgress(options, stats, now, interactive);
    }
  }
  const Clock::time_point end = Clock::now();
  if (interactive) std::cerr << "\n";
  const bool ended_by_us = (options.count != 0 && stats.frames >= uint64_t(options.count)) ||
                           cancel_on_signal.interrupted();
  if (ended_by_us) context.TryCancel();  // we have what we wanted: end the call
  const grpc::Status status = reader->Finish();
  if (!status.ok() && !ended_by_us) {
    std::cerr << fmt::format("iris stream: camera {} on {}: {}\n", options.camera_id,
                             options.client.server, DescribeStatus(status));
    if (stats.frames == 0) return status.error_code() == grpc::StatusCode::INVALID_ARGUMENT ? 2 : 1;
  }
  PrintSummary(options, stats, end);
  return status.ok() || ended_by_us ? 0 : 1;
}

}  // namespace

void AddStreamCommand(CLI::App& app, int* exit_code) {
  auto* stream = app.add_subcommand(
      "stream", "Stream frames of an irisd camera (over gRPC): save them or count them live");
  auto options = std::make_shared<StreamOptions>();
  AddClientOptions(stream, &options->client);
  stream->add_option("camera", options->camera_id, "Camera id, as `iris cameras` lists it")
      ->required();
  stream->add_flag("--undistort", options->undistort,
                   "Remove the lens distortion with the camera's calibration");
  stream
      ->add_option("--balance", options->balance,
                   "With --undistort: 0 crops to valid pixels, 1 keeps every source pixel")
      ->check(CLI::Range(0.0, 1.0));
  stream->add_option("--count,-n", options->count, "Frames to receive (0: until Ctrl-C)")
      ->check(CLI::NonNegativeNumber);
  stream->add_option("--out,-o", options->out_dir,
                     "Save frames here (RAW and PNG as .png, JPEG as .jpg)");
  stream->add_option("--encoding", options->encoding, "raw, png or jpeg")
      ->check(CLI::IsMember({"raw", "png", "jpeg"}))
      ->capture_default_str();
  stream->add_option("--max-fps", options->max_fps, "At most this many frames per second")
      ->check(CLI::NonNegativeNumber);
  stream->add_option("--scale", options->scale, "Output size as a fraction of the camera's")
      ->check(CLI::Range(0.01, 1.0));
  stream->callback([exit_code, options] { *exit_code = RunStream(*options); });
}

}  // namespace iris::cli
