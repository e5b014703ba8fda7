// irisd's Prometheus metrics (--metrics host:port), served over HTTP at
// /metrics. One Metrics per irisd; the services are given a pointer to it,
// null when metrics are off, and call its typed handles.
//
// The cameras' own counters (frames, rate, missed frames, reconnects, last
// frame age) are read from their grabbers when scraped, so they cost
// nothing per frame; what the services count is a few atomic adds.
//
//   auto metrics = Metrics::Serve("127.0.0.1:9464", *cameras);
//   curl http://127.0.0.1:9464/metrics
//
// The endpoint is cpp-httplib's server on one worker thread of its own
// (metrics.cc says why not prometheus-cpp's Exposer).
//
// Thread-safe.
#pragma once

#include <cstddef>
#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <string_view>

#include "absl/status/statusor.h"
#include "absl/time/time.h"

namespace prometheus {
class Counter;
class Gauge;
class Histogram;
class Registry;
}  // namespace prometheus

namespace grpc::experimental {
class ServerInterceptorFactoryInterface;
}  // namespace grpc::experimental

namespace iris::service {

class CameraManager;
struct ManagedCamera;

// The frame streams of one camera, added up (labels camera and serial).
class StreamMetrics {
 public:
  StreamMetrics(prometheus::Counter* frames, prometheus::Counter* bytes,
                prometheus::Counter* dropped, prometheus::Gauge* clients)
      : frames_(frames), bytes_(bytes), dropped_(dropped), clients_(clients) {}

  // A frame message written to a client, and the frames it skipped before it.
  void FrameSent(size_t bytes, uint64_t dropped_before);
  // A stream's client, counted while the stream lasts.
  class Client {
   public:
    explicit Client(StreamMetrics* metrics);  // null: counts nothing
    ~Client();
    Client(const Client&) = delete;
    Client& operator=(const Client&) = delete;

   private:
    StreamMetrics* const metrics_;
  };

 private:
  prometheus::Counter* const frames_;
  prometheus::Counter* const bytes_;
  prometheus::Counter* const dropped_;
  prometheus::Gauge* const clients_;
};

enum class SessionEvent {
  kCreated,
  kTakenOver,
  kSolved,
  kSolveFailed,
  kCommitted,
  kExpired,
  kClosed
};

class Metrics {
 public:
  // Serves /metrics on `address` ("host:port"; port 0 picks a free one) for
  // the cameras of `cameras` (borrowed; outlives the Metrics).
  // InvalidArgument for an address that is not host:port, Unavailable when
  // it cannot be listened on; both name the address.
  static absl::StatusOr<std::unique_ptr<Metrics>> Serve(const std::string& address,
                                                        const CameraManager& cameras);
  ~Metrics();
  Metrics(const Metrics&) = delete;
  Metrics& operator=(const Metrics&) = delete;

  int port() const { return port_; }

  // The text exposition a scrape gets.
  std::string Scrape() const;

  // The streams of `camera`, one of the cameras given to Serve.
  StreamMetrics* StreamsOf(const ManagedCamera& camera);

  // A finished gRPC call: `method` as "/package.Service/Method", `code` a
  // grpc::StatusCode.
  void RequestDone(std::string_view method, int code, absl::Duration latency);
  // Counts every call the server answers (registered on its builder).
  std::unique_ptr<grpc::experimental::ServerInterceptorFactoryInterface> MakeInterceptorFactory();

  void Session(SessionEvent event);
  void SessionEnded(absl::Duration lifetime);  // closed, expired or taken over
  void SolveTook(absl::Duration duration);
  void CommitTook(absl::Duration duration);  // the commit to the store, ok or not

 private:
  Metrics() = default;

  std::shared_ptr<prometheus::Registry> registry_;
  class CameraCollector;
  struct Families;
  class HttpEndpoint;

  std::shared_ptr<CameraCollector> cameras_collector_;
  std::map<const ManagedCamera*, std::unique_ptr<StreamMetrics>> streams_;
  std::unique_ptr<Families> families_;
  int port_ = 0;
  // Last, so that it stops serving scrapes first.
  std::unique_ptr<HttpEndpoint> endpoint_;
};

}  // namespace iris::service
