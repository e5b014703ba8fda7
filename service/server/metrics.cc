#include "metrics.h"

#include <fmt/format.h>
#include <google/protobuf/descriptor.h>
#include <grpcpp/support/server_interceptor.h>
#include <grpcpp/support/status.h>
#include <httplib.h>
#include <prometheus/collectable.h>
#include <prometheus/counter.h>
#include <prometheus/family.h>
#include <prometheus/gauge.h>
#include <prometheus/histogram.h>
#include <prometheus/registry.h>
#include <prometheus/text_serializer.h>

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <chrono>
#include <cstring>
#include <optional>
#include <thread>
#include <vector>

#include "iris/drivers/clock.h"
#include "iris/server/camera_manager.h"

namespace iris::service {
namespace {

using prometheus::ClientMetric;
using prometheus::MetricFamily;
using prometheus::MetricType;

// gRPC's names for its status codes, as clients print them.
constexpr const char* kCodeNames[] = {
    "OK",        "CANCELLED",      "UNKNOWN",           "INVALID_ARGUMENT",   "DEADLINE_EXCEEDED",
    "NOT_FOUND", "ALREADY_EXISTS", "PERMISSION_DENIED", "RESOURCE_EXHAUSTED", "FAILED_PRECONDITION",
    "ABORTED",   "OUT_OF_RANGE",   "UNIMPLEMENTED",     "INTERNAL",           "UNAVAILABLE",
    "DATA_LOSS", "UNAUTHENTICATED"};

std::string CodeName(int code) {
  return code >= 0 && code < int(std::size(kCodeNames)) ? kCodeNames[code] : std::to_string(code);
}

// A method label only for the methods irisd has, so that clients calling
// made-up names cannot grow the metrics without bound.
std::string MethodLabel(std::string_view method) {
  if (method == "/grpc.health.v1.Health/Check" || method == "/grpc.health.v1.Health/Watch") {
    return std::string(method);
  }
  // "/iris.v1.CameraService/GetCamera" is "iris.v1.CameraService.GetCamera" to protobuf.
  if (method.size() < 2 || method[0] != '/') return "unknown";
  std::string full_name(method.substr(1));
  std::replace(full_name.begin(), full_name.end(), '/', '.');
  if (google::protobuf::DescriptorPool::generated_pool()->FindMethodByName(full_name) != nullptr) {
    return std::string(method);
  }
  return "unknown";
}

// "host:port" with a port of 0 to 65535. A bare port is refused: it says
// nothing of the interface, and the endpoint has no token.
bool IsHostPort(std::string_view address) {
  const size_t colon = address.rfind(':');
  if (colon == std::string_view::npos || colon == 0) return false;
  const std::string_view port = address.substr(colon + 1);
  int value = -1;
  const auto [end, error] = std::from_chars(port.data(), port.data() + port.size(), value);
  return error == std::errc() && end == port.data() + port.size() && value >= 0 && value <= 65535;
}

ClientMetric Sample(const ManagedCamera& camera, double value) {
  ClientMetric metric;
  metric.label = {{"camera", camera.id}, {"serial", camera.info.serial}};
  metric.counter.value = value;
  metric.gauge.value = value;
  return metric;
}

// Seconds everywhere, as Prometheus wants.
double Seconds(absl::Duration duration) { return absl::ToDoubleSeconds(duration); }

class RequestInterceptor final : public grpc::experimental::Interceptor {
 public:
  RequestInterceptor(Metrics* metrics, const char* method)
      : metrics_(metrics), method_(method), start_ns_(drivers::MonotonicNowNs()) {}

  // A call that ends without a status sent (the client went first) counts
  // as CANCELLED.
  ~RequestInterceptor() override {
    metrics_->RequestDone(
        method_, code_, absl::Nanoseconds(end_ns_.value_or(drivers::MonotonicNowNs()) - start_ns_));
  }

  void Intercept(grpc::experimental::InterceptorBatchMethods* methods) override {
    if (methods->QueryInterceptionHookPoint(
            grpc::experimental::InterceptionHookPoints::PRE_SEND_STATUS)) {
      code_ = methods->GetSendStatus().error_code();
      end_ns_ = drivers::MonotonicNowNs();
    }
    methods->Proceed();
  }

 private:
  Metrics* const metrics_;
  const std::string method_;
  const int64_t start_ns_;
  std::optional<int64_t> end_ns_;
  int code_ = grpc::StatusCode::CANCELLED;
};

class RequestInterceptorFactory final
    : public grpc::experimental::ServerInterceptorFactoryInterface {
 public:
  explicit RequestInterceptorFactory(Metrics* metrics) : metrics_(metrics) {}

  grpc::experimental::Interceptor* CreateServerInterceptor(
      grpc::experimental::ServerRpcInfo* info) override {
    return new RequestInterceptor(metrics_, info->method());
  }

 private:
  Metrics* const metrics_;
};

}  // namespace

// The cameras' grabber statistics, read when scraped.
class Metrics::CameraCollector final : public prometheus::Collectable {
 public:
  explicit CameraCollector(const CameraManager& cameras) : cameras_(cameras) {}

  std::vector<MetricFamily> Collect() const override {
    std::vector<MetricFamily> families = {
        {"iris_camera_frames_total", "Frames the camera delivered", MetricType::Counter, {}},
        {"iris_camera_frames_missed_total",
         "Frames lost at the camera or on its link (sequence gaps)",
         MetricType::Counter,
         {}},
        {"iris_camera_grab_errors_total",
         "Failed grabs other than timeouts",
         MetricType::Counter,
         {}},
        {"iris_camera_reconnects_total",
         "Times the camera was reopened after it was lost",
         MetricType::Counter,
         {}},
        {"iris_camera_fps", "Frames per second over the last second", MetricType::Gauge, {}},
        {"iris_camera_connected",
         "1 while the camera streams, 0 while it is reopened",
         MetricType::Gauge,
         {}},
        {"iris_camera_subscribers", "Consumers fed by the camera's grabber", MetricType::Gauge, {}},
        {"iris_camera_last_frame_age_seconds",
         "Seconds since the camera's last frame",
         MetricType::Gauge,
         {}},
    };
    for (const auto& camera : cameras_.cameras()) {
      const drivers::GrabberStats stats = camera->grabber->Stats();
      const double values[] = {double(stats.frames_grabbed),
                               double(stats.frames_missed),
                               double(stats.grab_errors),
                               double(stats.reconnects),
                               stats.fps,
                               stats.connected ? 1.0 : 0.0,
                               double(camera->grabber->SubscriberCount())};
      for (size_t i = 0; i < std::size(values); ++i) {
        families[i].metric.push_back(Sample(*camera, values[i]));
      }
      if (stats.last_frame_age) {
        families.back().metric.push_back(Sample(*camera, Seconds(*stats.last_frame_age)));
      }
    }
    return families;
  }

 private:
  const CameraManager& cameras_;
};

// Answers GET /metrics with cpp-httplib, on one worker thread: a scrape
// every few seconds needs no more, and a client that sends nothing holds it
// for at most kIoTimeout. (prometheus-cpp's own Exposer, on Debian's
// civetweb, crashed irisd in glibc's printf on its first scrape; most likely
// its 100 KB worker stacks overflowed, as libquadmath, there for the
// solvers, registers a printf modifier that sends every printf down a
// slower, deeper path. The same Exposer works in a small program.)
class Metrics::HttpEndpoint {
 public:
  // Unavailable naming the address and the system's reason.
  static absl::StatusOr<std::unique_ptr<HttpEndpoint>> Listen(const std::string& address,
                                                              const Metrics* metrics) {
    const size_t colon = address.rfind(':');
    std::string host = address.substr(0, colon);
    if (host.size() > 2 && host.front() == '[' && host.back() == ']') {
      host = host.substr(1, host.size() - 2);  // [::1]
    }
    int port = 0;
    const std::string port_text = address.substr(colon + 1);
    std::from_chars(port_text.data(), port_text.data() + port_text.size(), port);
    auto endpoint = std::unique_ptr<HttpEndpoint>(new HttpEndpoint);
    httplib::Server& server = endpoint->server_;
    server.new_task_queue = [] { return new httplib::ThreadPool(1); };
    server.set_read_timeout(kIoTimeout);
    server.set_write_timeout(kIoTimeout);
    server.set_keep_alive_max_count(1);
    server.Get("/metrics", [metrics](const httplib::Request&, httplib::Response& response) {
      response.set_content(metrics->Scrape(), "text/plain; version=0.0.4; charset=utf-8");
    });
    server.set_error_handler([](const httplib::Request&, httplib::Response& response) {
      if (response.status == 404) response.set_content("not found: try /metrics\n", "text/plain");
    });
    errno = 0;
    if (port == 0) {
      endpoint->port_ = server.bind_to_any_port(host);  // -1 when it cannot
    } else {
      endpoint->port_ = server.bind_to_port(host, port) ? port : -1;
    }
    if (endpoint->port_ < 0) {
      return absl::UnavailableError(fmt::format(
          "metrics = '{}': cannot listen there ({}); expected host:port of this host, "
          "e.g. 127.0.0.1:9464",
          address, errno != 0 ? std::strerror(errno) : "the host is not an address of this host"));
    }
    endpoint->thread_ = std::thread([&server] { server.listen_after_bind(); });
    return endpoint;
  }

  ~HttpEndpoint() {
    server_.stop();
    if (thread_.joinable()) thread_.join();
  }

  int port() const { return port_; }

 private:
  static constexpr std::chrono::seconds kIoTimeout{2};

  HttpEndpoint() = default;

  httplib::Server server_;
  int port_ = 0;
  std::thread thread_;
};

struct Metrics::Families {
  explicit Families(prometheus::Registry& registry)
      : stream_frames(prometheus::BuildCounter()
                          .Name("iris_stream_frames_sent_total")
                          .Help("Frames StreamFrames sent to clients")
                          .Register(registry)),
        stream_bytes(prometheus::BuildCounter()
                         .Name("iris_stream_bytes_sent_total")
                         .Help("Bytes of the frame messages StreamFrames sent")
                         .Register(registry)),
        stream_dropped(prometheus::BuildCounter()
                           .Name("iris_stream_frames_dropped_total")
                           .Help("Frames a stream skipped: its client was slower than the "
                                 "camera, or max_fps")
                           .Register(registry)),
        stream_clients(prometheus::BuildGauge()
                           .Name("iris_stream_clients")
                           .Help("StreamFrames calls open")
                           .Register(registry)),
        requests(prometheus::BuildCounter()
                     .Name("iris_grpc_requests_total")
                     .Help("gRPC calls answered, by method and status code")
                     .Register(registry)),
        request_seconds(prometheus::BuildHistogram()
                            .Name("iris_grpc_request_duration_seconds")
                            .Help("gRPC call duration, by method and status code (a stream: "
                                  "its whole life)")
                            .Register(registry)),
        sessions(prometheus::BuildCounter()
                     .Name("iris_calibration_sessions_total")
                     .Help("Calibration session events: created, taken_over, solved, "
                           "solve_failed, committed, expired, closed")
                     .Register(registry)),
        session_seconds(prometheus::BuildHistogram()
                            .Name("iris_calibration_session_duration_seconds")
                            .Help("Calibration sessions' life, from created to closed, expired "
                                  "or taken over")
                            .Register(registry)),
        solve_seconds(prometheus::BuildHistogram()
                          .Name("iris_calibration_solve_duration_seconds")
                          .Help("Time a calibration session's Solve took")
                          .Register(registry)),
        commit_seconds(prometheus::BuildHistogram()
                           .Name("iris_store_commit_duration_seconds")
                           .Help("Time a commit to the calibration store took (written and "
                                 "synced, or failed)")
                           .Register(registry)),
        session_lifetime(session_seconds.Add(
            {},
            prometheus::Histogram::BucketBoundaries{1, 5, 15, 30, 60, 120, 300, 600, 1800, 3600})),
        solve(solve_seconds.Add({}, prometheus::Histogram::BucketBoundaries{0.05, 0.1, 0.25, 0.5, 1,
                                                                            2.5, 5, 10, 30, 60})),
        commit(commit_seconds.Add(
            {}, prometheus::Histogram::BucketBoundaries{0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025,
                                                        0.05, 0.1, 0.25, 0.5, 1, 2.5})) {}

  prometheus::Family<prometheus::Counter>& stream_frames;
  prometheus::Family<prometheus::Counter>& stream_bytes;
  prometheus::Family<prometheus::Counter>& stream_dropped;
  prometheus::Family<prometheus::Gauge>& stream_clients;
  prometheus::Family<prometheus::Counter>& requests;
  prometheus::Family<prometheus::Histogram>& request_seconds;
  prometheus::Family<prometheus::Counter>& sessions;
  prometheus::Family<prometheus::Histogram>& session_seconds;
  prometheus::Family<prometheus::Histogram>& solve_seconds;
  prometheus::Family<prometheus::Histogram>& commit_seconds;
  prometheus::Histogram& session_lifetime;
  prometheus::Histogram& solve;
  prometheus::Histogram& commit;
};

void StreamMetrics::FrameSent(size_t bytes, uint64_t dropped_before) {
  frames_->Increment();
  bytes_->Increment(double(bytes));
  if (dropped_before > 0) dropped_->Increment(double(dropped_before));
}

StreamMetrics::Client::Client(StreamMetrics* metrics) : metrics_(metrics) {
  if (metrics_ != nullptr) metrics_->clients_->Increment();
}

StreamMetrics::Client::~Client() {
  if (metrics_ != nullptr) metrics_->clients_->Decrement();
}

absl::StatusOr<std::unique_ptr<Metrics>> Metrics::Serve(const std::string& address,
                                                        const CameraManager& cameras) {
  if (!IsHostPort(address)) {
    return absl::InvalidArgumentError(fmt::format(
        "metrics = '{}': expected host:port to serve metrics on, e.g. 127.0.0.1:9464", address));
  }
  auto metrics = std::unique_ptr<Metrics>(new Metrics);
  metrics->registry_ = std::make_shared<prometheus::Registry>();
  metrics->families_ = std::make_unique<Families>(*metrics->registry_);
  for (const auto& camera : cameras.cameras()) {
    const prometheus::Labels labels = {{"camera", camera->id}, {"serial", camera->info.serial}};
    Families& f = *metrics->families_;
    metrics->streams_[camera.get()] = std::make_unique<StreamMetrics>(
        &f.stream_frames.Add(labels), &f.stream_bytes.Add(labels), &f.stream_dropped.Add(labels),
        &f.stream_clients.Add(labels));
  }
  metrics->cameras_collector_ = std::make_shared<CameraCollector>(cameras);
  absl::StatusOr<std::unique_ptr<HttpEndpoint>> endpoint =
      HttpEndpoint::Listen(address, metrics.get());
  if (!endpoint.ok()) return endpoint.status();
  metrics->endpoint_ = *std::move(endpoint);
  metrics->port_ = metrics->endpoint_->port();
  return metrics;
}

Metrics::~Metrics() = default;

std::string Metrics::Scrape() const {
  std::vector<MetricFamily> families = registry_->Collect();
  for (MetricFamily& family : cameras_collector_->Collect()) families.push_back(std::move(family));
  return prometheus::TextSerializer().Serialize(families);
}

StreamMetrics* Metrics::StreamsOf(const ManagedCamera& camera) {
  const auto it = streams_.find(&camera);
  return it == streams_.end() ? nullptr : it->second.get();
}

void Metrics::RequestDone(std::string_view method, int code, absl::Duration latency) {
  const prometheus::Labels labels = {{"method", MethodLabel(method)}, {"code", CodeName(code)}};
  families_->requests.Add(labels).Increment();
  // Unary calls take milliseconds, streams and watches minutes.
  static const prometheus::Histogram::BucketBoundaries kBuckets = {
      0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1, 2.5, 5, 10, 30, 60, 300};
  families_->request_seconds.Add(labels, kBuckets).Observe(Seconds(latency));
}

std::unique_ptr<grpc::experimental::ServerInterceptorFactoryInterface>
Metrics::MakeInterceptorFactory() {
  return std::make_unique<RequestInterceptorFactory>(this);
}

void Metrics::Session(SessionEvent event) {
  const char* name = "";
  switch (event) {
    case SessionEvent::kCreated:
      name = "created";
      break;
    case SessionEvent::kTakenOver:
      name = "taken_over";
      break;
    case SessionEvent::kSolved:
      name = "solved";
      break;
    case SessionEvent::kSolveFailed:
      name = "solve_failed";
      break;
    case SessionEvent::kCommitted:
      name = "committed";
      break;
    case SessionEvent::kExpired:
      name = "expired";
      break;
    case SessionEvent::kClosed:
      name = "closed";
      break;
  }
  families_->sessions.Add({{"event", name}}).Increment();
}

void Metrics::SessionEnded(absl::Duration lifetime) {
  families_->session_lifetime.Observe(Seconds(lifetime));
}

void Metrics::SolveTook(absl::Duration duration) { families_->solve.Observe(Seconds(duration)); }

void Metrics::CommitTook(absl::Duration duration) { families_->commit.Observe(Seconds(duration)); }

}  // namespace iris::service
