// RAII owners for the GLib and Aravis objects this backend holds. Private to
// drivers/aravis/.
//
// Ownership: GObjectPtr<T> owns one reference (g_object_unref on reset);
// Adopt() takes over a reference the caller already owns ("transfer full"),
// Retain() adds one to a borrowed pointer ("transfer none"). GErrorPtr owns a
// GError; GFreePtr owns g_malloc'ed memory (the arrays Aravis "dup"s).
#pragma once

#include <arv.h>

#include <memory>
#include <string>
#include <utility>

namespace iris::drivers::aravis {

template <typename T>
class GObjectPtr {
 public:
  GObjectPtr() = default;
  static GObjectPtr Adopt(T* object) { return GObjectPtr(object); }
  static GObjectPtr Retain(T* object) {
    if (object != nullptr) g_object_ref(object);
    return GObjectPtr(object);
  }
  GObjectPtr(const GObjectPtr&) = delete;
  GObjectPtr& operator=(const GObjectPtr&) = delete;
  GObjectPtr(GObjectPtr&& other) noexcept : object_(std::exchange(other.object_, nullptr)) {}
  GObjectPtr& operator=(GObjectPtr&& other) noexcept {
    if (this != &other) reset(std::exchange(other.object_, nullptr));
    return *this;
  }
  ~GObjectPtr() { reset(); }

  T* get() const { return object_; }
  T* operator->() const { return object_; }
  explicit operator bool() const { return object_ != nullptr; }
  // Gives up ownership without unreferencing.
  T* release() { return std::exchange(object_, nullptr); }
  void reset(T* object = nullptr) {
    T* old = std::exchange(object_, object);
    if (old != nullptr) g_object_unref(old);
  }

 private:
  explicit GObjectPtr(T* object) : object_(object) {}
  T* object_ = nullptr;
};

// Pass `error.out()` where Aravis wants a GError**; false means success.
class GErrorPtr {
 public:
  GErrorPtr() = default;
  GErrorPtr(const GErrorPtr&) = delete;
  GErrorPtr& operator=(const GErrorPtr&) = delete;
  ~GErrorPtr() { clear(); }

  GError** out() {
    clear();
    return &error_;
  }
  const GError* get() const { return error_; }
  explicit operator bool() const { return error_ != nullptr; }
  std::string message() const {
    return error_ != nullptr && error_->message != nullptr ? error_->message : "";
  }
  void clear() {
    if (error_ != nullptr) g_error_free(std::exchange(error_, nullptr));
  }

 private:
  GError* error_ = nullptr;
};

struct GFreeDeleter {
  void operator()(void* memory) const { g_free(memory); }
};
template <typename T>
using GFreePtr = std::unique_ptr<T, GFreeDeleter>;

}  // namespace iris::drivers::aravis
