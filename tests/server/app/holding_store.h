// A SessionStore wrapper for tests that must catch an asynchronous build in the act.
#pragma once

#include <chrono>
#include <condition_variable>
#include <memory>
#include <mutex>
#include <string>
#include <string_view>
#include <vector>

#include "tests/server/app/forwarding_store.h"

namespace flexi::server::test {

// A store that holds putAsset, when armed, until released: SessionManager::build stores the mesh
// right after the engine's setup, so an asynchronous build armed this way stays "building" for as
// long as the test needs. Armed for appends, it holds the journal's append instead, which an edit
// makes with its session locked. Everything else is passed through.
class HoldingStore final : public ForwardingStore {
 public:
  explicit HoldingStore(std::shared_ptr<SessionStore> inner) : ForwardingStore(std::move(inner)) {}
  void arm() {
    std::lock_guard<std::mutex> lock(mu_);
    armed_ = true;
  }
  /// Holds append (a journaled edit, with its session locked) instead, until released.
  void armAppends() {
    std::lock_guard<std::mutex> lock(mu_);
    armed_ = appends_ = true;
  }
  /// Waits until a putAsset is held (at most `timeout`).
  bool waitHeld(std::chrono::seconds timeout) {
    std::unique_lock<std::mutex> lock(mu_);
    return cv_.wait_for(lock, timeout, [&] { return held_; });
  }
  void release() {
    std::lock_guard<std::mutex> lock(mu_);
    armed_ = appends_ = false;
    cv_.notify_all();
  }

  Expected<std::string> putAsset(std::string_view bytes, std::string_view media_type) override {
    hold(false);
    return inner().putAsset(bytes, media_type);
  }
  Expected<std::uint64_t> append(const std::string& id, std::uint64_t expected, std::string_view edit,
                                 const LeaseFence& fence = {}) override {
    hold(true);
    return inner().append(id, expected, edit, fence);
  }

 private:
  // Waits while armed for this kind of call (`append`: appends, else putAsset).
  void hold(bool append) {
    std::unique_lock<std::mutex> lock(mu_);
    if (armed_ && appends_ == append) {
      held_ = true;
      cv_.notify_all();
      cv_.wait(lock, [&] { return !armed_; });
    }
  }

  std::mutex mu_;
  std::condition_variable cv_;
  bool armed_ = false, appends_ = false, held_ = false;
};

}  // namespace flexi::server::test
