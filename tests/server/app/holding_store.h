// A SessionStore wrapper for tests that must catch an asynchronous build in the act.
#pragma once

#include <chrono>
#include <condition_variable>
#include <memory>
#include <mutex>
#include <string>
#include <string_view>
#include <vector>

#include "server/store/session_store.h"

namespace flexi::server::test {

// A store that holds putAsset, when armed, until released: SessionManager::build stores the mesh
// right after the engine's setup, so an asynchronous build armed this way stays "building" for as
// long as the test needs. Armed for appends, it holds the journal's append instead, which an edit
// makes with its session locked. Everything else is passed through.
class HoldingStore final : public SessionStore {
 public:
  explicit HoldingStore(std::shared_ptr<SessionStore> inner) : inner_(std::move(inner)) {}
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
    return inner_->putAsset(bytes, media_type);
  }
  Expected<Asset> getAsset(const std::string& id) override { return inner_->getAsset(id); }
  bool hasAsset(const std::string& id) override { return inner_->hasAsset(id); }
  Status createSession(const std::string& id, std::string_view meta) override {
    return inner_->createSession(id, meta);
  }
  Expected<SessionRecord> loadSession(const std::string& id) override { return inner_->loadSession(id); }
  Expected<std::vector<SessionSummary>> listSessions() override { return inner_->listSessions(); }
  Status deleteSession(const std::string& id) override { return inner_->deleteSession(id); }
  Status touch(const std::string& id) override { return inner_->touch(id); }
  Status checkWritable() override { return inner_->checkWritable(); }
  Status addAssetRefs(const std::string& id, const std::vector<std::string>& assets) override {
    return inner_->addAssetRefs(id, assets);
  }
  Expected<std::vector<std::string>> assetRefs(const std::string& id) override { return inner_->assetRefs(id); }
  Expected<std::uint64_t> append(const std::string& id, std::uint64_t expected, std::string_view edit,
                                 const LeaseFence& fence = {}) override {
    hold(true);
    return inner_->append(id, expected, edit, fence);
  }
  Status putSnapshot(const std::string& id, std::uint64_t revision, std::string_view state,
                     const LeaseFence& fence = {}) override {
    return inner_->putSnapshot(id, revision, state, fence);
  }
  Expected<std::uint64_t> compactJournal(const std::string& id, std::uint64_t through,
                                         const LeaseFence& fence = {}) override {
    return inner_->compactJournal(id, through, fence);
  }
  Expected<SessionLease> claimLease(const std::string& id, const std::string& node,
                                    std::chrono::milliseconds ttl) override {
    return inner_->claimLease(id, node, ttl);
  }
  Expected<SessionLease> renewLease(const std::string& id, const LeaseFence& f, std::chrono::milliseconds ttl) override {
    return inner_->renewLease(id, f, ttl);
  }
  Status releaseLease(const std::string& id, const LeaseFence& f) override { return inner_->releaseLease(id, f); }
  Expected<std::optional<SessionLease>> currentLease(const std::string& id) override { return inner_->currentLease(id); }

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

  std::shared_ptr<SessionStore> inner_;
  std::mutex mu_;
  std::condition_variable cv_;
  bool armed_ = false, appends_ = false, held_ = false;
};

}  // namespace flexi::server::test
