#include "frame_streams.h"

#include <fmt/format.h>

#include <string>
#include <utility>

#include "status.h"

namespace iris::service {
namespace {

// Undistortion maps kept for feeds to come (each 4 bytes per output pixel).
constexpr size_t kMaxCachedMaps = 8;

}  // namespace

FrameSubscription::Slot::~Slot() {
  if (streams != nullptr) streams->ReleaseSlot(*this);
}

uint64_t FrameSubscription::upstream_dropped() const {
  return feed_ ? feed_->dropped() - upstream_dropped_at_start_ : 0;
}

FrameStreams::~FrameStreams() = default;

FrameStreams::FeedKey FrameStreams::KeyOf(const UndistortRequest& request) {
  return FeedKey{request.lens.model,  request.lens.width,
                 request.lens.height, request.lens.params,
                 request.width,       request.height,
                 request.balance,     request.format ? int(*request.format) : -1};
}

absl::StatusOr<std::unique_ptr<FrameSubscription::Slot>> FrameStreams::TakeSlot(
    const ManagedCamera& camera, const Subscriber& subscriber) {
  std::lock_guard lock(mutex_);
  CameraState& state = cameras_[&camera];
  if (subscriber.stream && state.streams >= max_streams_) {
    return absl::ResourceExhaustedError(
        fmt::format("camera {} already has {} frame streams, the most this irisd allows "
                    "(--max-streams-per-camera); close one, or share a stream",
                    camera.id, state.streams));
  }
  auto client = state.per_client.find(subscriber.client);
  if (client == state.per_client.end()) {
    client = state.per_client.emplace(std::string(subscriber.client), 0).first;
  }
  if (client->second >= max_per_client_) {
    return absl::ResourceExhaustedError(
        fmt::format("this client ({}) already has {} frame calls open on camera {}, the most "
                    "this irisd allows one connection (--max-streams-per-client); close one",
                    Echo(subscriber.client), client->second, camera.id));
  }
  ++client->second;
  if (subscriber.stream) ++state.streams;
  return std::make_unique<FrameSubscription::Slot>(this, &camera, subscriber.client,
                                                   subscriber.stream);
}

void FrameStreams::ReleaseSlot(const FrameSubscription::Slot& slot) {
  std::lock_guard lock(mutex_);
  CameraState& state = cameras_[slot.camera];
  if (slot.counts_for_camera) --state.streams;
  auto client = state.per_client.find(slot.client);
  if (client != state.per_client.end() && --client->second <= 0) state.per_client.erase(client);
}

void FrameStreams::ShareEncoder(const ManagedCamera& camera, const FrameSpec& spec,
                                FrameSubscription& subscription) {
  const EncodeKey key{subscription.feed_.get(), int(spec.encoding),
                      spec.encoding == v1::ENCODING_JPEG ? spec.jpeg_quality : 0, spec.scale,
                      spec.format ? int(*spec.format) : -1};
  std::lock_guard lock(mutex_);
  auto& encoders = cameras_[&camera].encoders;
  std::erase_if(encoders, [](const auto& entry) { return entry.second.expired(); });
  std::weak_ptr<EncodedFrames>& entry = encoders[key];
  subscription.encoded_ = entry.lock();
  if (subscription.encoded_ == nullptr) {
    subscription.encoded_ = std::make_shared<EncodedFrames>(
        spec, subscription.feed_ ? subscription.feed_->shared_map() : nullptr, &encoder_slots_);
    entry = subscription.encoded_;
  }
}

absl::StatusOr<FrameSubscription> FrameStreams::SubscribeRaw(const ManagedCamera& camera,
                                                             const Subscriber& subscriber,
                                                             const FrameSpec& spec) {
  auto slot = TakeSlot(camera, subscriber);
  if (!slot.ok()) return slot.status();
  FrameSubscription subscription;
  subscription.slot_ = *std::move(slot);
  ShareEncoder(camera, spec, subscription);
  subscription.queue_ = camera.grabber->Subscribe(queue_);
  return subscription;
}

absl::StatusOr<std::shared_ptr<const calib::UndistortMap>> FrameStreams::MapFor(
    const FeedKey& key, const UndistortRequest& request) {
  FeedKey map_key = key;
  map_key.format = -1;  // one map serves every format
  {
    std::lock_guard lock(mutex_);
    for (auto it = maps_.begin(); it != maps_.end(); ++it) {
      if (it->first != map_key) continue;
      maps_.splice(maps_.begin(), maps_, it);
      return maps_.front().second;
    }
  }
  // Tens of milliseconds for a megapixel: not under the lock. Two callers
  // may both make it; the second one's is dropped.
  absl::StatusOr<calib::UndistortMap> made = calib::UndistortMap::Create(
      request.lens,
      calib::UndistortedCameraOptions{
          .balance = request.balance, .width = request.width, .height = request.height});
  if (!made.ok()) {
    return absl::InvalidArgumentError(fmt::format("cannot undistort with this calibration: {}",
                                                  std::string(made.status().message())));
  }
  auto map = std::make_shared<const calib::UndistortMap>(*std::move(made));
  std::lock_guard lock(mutex_);
  maps_.emplace_front(map_key, map);
  if (maps_.size() > kMaxCachedMaps) maps_.pop_back();
  return map;
}

absl::StatusOr<FrameSubscription> FrameStreams::SubscribeUndistorted(
    const ManagedCamera& camera, const Subscriber& subscriber, const UndistortRequest& request,
    const FrameSpec& spec) {
  auto slot = TakeSlot(camera, subscriber);
  if (!slot.ok()) return slot.status();
  const FeedKey key = KeyOf(request);
  FrameSubscription subscription;
  subscription.slot_ = *std::move(slot);
  {
    std::lock_guard lock(mutex_);
    CameraState& state = cameras_[&camera];
    std::erase_if(state.feeds, [](const auto& entry) { return entry.second.expired(); });
    if (auto it = state.feeds.find(key); it != state.feeds.end()) {
      subscription.feed_ = it->second.lock();
    }
  }
  if (subscription.feed_ == nullptr) {
    auto map = MapFor(key, request);
    if (!map.ok()) return map.status();
    std::lock_guard lock(mutex_);
    // Another first subscriber may have won the race while the map was made;
    // the feed (a thread and a subscription) is started by the winner only.
    std::weak_ptr<UndistortedFeed>& entry = cameras_[&camera].feeds[key];
    if (auto existing = entry.lock()) {
      subscription.feed_ = std::move(existing);
    } else {
      auto feed = std::make_shared<UndistortedFeed>(camera.grabber.get(), *std::move(map),
                                                    request.format, camera.id);
      entry = feed;
      subscription.feed_ = std::move(feed);
    }
  }
  ShareEncoder(camera, spec, subscription);
  subscription.upstream_dropped_at_start_ = subscription.feed_->dropped();
  subscription.queue_ = subscription.feed_->Subscribe(queue_);
  return subscription;
}

drivers::SubscriptionOptions FrameStreams::QueueOptions(int queue_frames) {
  if (queue_frames <= 1) return {drivers::QueuePolicy::kLatestFrame};
  return {drivers::QueuePolicy::kDropOldest, size_t(queue_frames)};
}

int FrameStreams::Streams(const ManagedCamera& camera) const {
  std::lock_guard lock(mutex_);
  auto it = cameras_.find(&camera);
  return it == cameras_.end() ? 0 : it->second.streams;
}

int FrameStreams::Feeds(const ManagedCamera& camera) const {
  std::lock_guard lock(mutex_);
  auto it = cameras_.find(&camera);
  if (it == cameras_.end()) return 0;
  int running = 0;
  for (const auto& [key, feed] : it->second.feeds) running += feed.expired() ? 0 : 1;
  return running;
}

}  // namespace iris::service
