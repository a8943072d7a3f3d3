// A SessionStore that passes every call to another one: the base of the tests' store decorators,
// which override only the calls they intercept (hold, count, fail).
#pragma once

#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "server/store/session_store.h"

namespace flexi::server::test {

class ForwardingStore : public SessionStore {
 public:
  explicit ForwardingStore(std::shared_ptr<SessionStore> inner) : inner_(std::move(inner)) {}

  Expected<std::string> putAsset(std::string_view b, std::string_view t) override { return inner_->putAsset(b, t); }
  Expected<Asset> getAsset(const std::string& id) override { return inner_->getAsset(id); }
  bool hasAsset(const std::string& id) override { return inner_->hasAsset(id); }
  Status createSession(const std::string& id, std::string_view m) override { return inner_->createSession(id, m); }
  Expected<SessionRecord> loadSession(const std::string& id) override { return inner_->loadSession(id); }
  Expected<std::vector<SessionSummary>> listSessions() override { return inner_->listSessions(); }
  Status deleteSession(const std::string& id) override { return inner_->deleteSession(id); }
  Status touch(const std::string& id) override { return inner_->touch(id); }
  Status checkWritable() override { return inner_->checkWritable(); }
  Status addAssetRefs(const std::string& id, const std::vector<std::string>& a) override {
    return inner_->addAssetRefs(id, a);
  }
  Expected<std::vector<std::string>> assetRefs(const std::string& id) override { return inner_->assetRefs(id); }
  Expected<std::uint64_t> append(const std::string& id, std::uint64_t expected, std::string_view edit,
                                 const LeaseFence& fence = {}) override {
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

 protected:
  SessionStore& inner() { return *inner_; }

 private:
  std::shared_ptr<SessionStore> inner_;
};

}  // namespace flexi::server::test
