// Ownership at the SessionManager (session_manager.h "Ownership"): two managers ("nodes") on one
// store. A node whose lease was taken writes nothing more and tells its subscribers to reconnect;
// a node cut off from the store stops serving before its lease can expire; a node asked for a
// session another node holds answers 503 "owned by another node".
#include <gtest/gtest.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <sstream>
#include <thread>

#include "core/io/obj_writer.h"
#include "core/mesh/primitives.h"
#include "server/app/api.h"
#include "server/app/session_manager.h"
#include "server/store/sqlite_store.h"
#include "tests/server/app/mesh_dir_fixture.h"

namespace flexi::server {
namespace {

using namespace std::chrono_literals;
using nlohmann::json;

struct Fixture : MeshDirFixture {
  std::shared_ptr<SessionStore> store;
  Fixture() : MeshDirFixture("flexi_lease_") {
    auto opened = openSqliteStore((dir / "store").string());
    EXPECT_TRUE(opened.hasValue()) << opened.status().toString();
    if (opened) store = std::move(opened).value();
  }
};

ManagerOptions node(const std::string& id, std::chrono::milliseconds ttl = 10s) {
  ManagerOptions o;
  o.texturing.atlas_size = 256;
  o.texturing.renderer.kind = render::RendererKind::kCpu;
  o.node_id = id;
  o.lease_ttl = ttl;
  return o;
}

// An edit every session accepts: one more sticker (its photo need not exist to be journaled).
json stickerEdit(int k) { return {{"op", "add_sticker"}, {"image", "photo-" + std::to_string(k)}}; }

// The store of one node, whose connection to the real store can be cut (a network partition):
// then every call fails with kUnavailable, as the PostgreSQL store's do when the database is
// unreachable.
class CuttableStore final : public SessionStore {
 public:
  explicit CuttableStore(std::shared_ptr<SessionStore> inner) : inner_(std::move(inner)) {}
  void cut(bool on) { cut_ = on; }

  Expected<std::string> putAsset(std::string_view b, std::string_view t) override {
    if (cut_) return down();
    return inner_->putAsset(b, t);
  }
  Expected<Asset> getAsset(const std::string& id) override {
    if (cut_) return down();
    return inner_->getAsset(id);
  }
  bool hasAsset(const std::string& id) override { return !cut_ && inner_->hasAsset(id); }
  Status createSession(const std::string& id, std::string_view m) override {
    if (cut_) return down();
    return inner_->createSession(id, m);
  }
  Expected<SessionRecord> loadSession(const std::string& id) override {
    if (cut_) return down();
    return inner_->loadSession(id);
  }
  Expected<std::vector<SessionSummary>> listSessions() override {
    if (cut_) return down();
    return inner_->listSessions();
  }
  Status deleteSession(const std::string& id) override {
    if (cut_) return down();
    return inner_->deleteSession(id);
  }
  Status touch(const std::string& id) override {
    if (cut_) return down();
    return inner_->touch(id);
  }
  Status checkWritable() override {
    if (cut_) return down();
    return inner_->checkWritable();
  }
  Status addAssetRefs(const std::string& id, const std::vector<std::string>& a) override {
    if (cut_) return down();
    return inner_->addAssetRefs(id, a);
  }
  Expected<std::vector<std::string>> assetRefs(const std::string& id) override {
    if (cut_) return down();
    return inner_->assetRefs(id);
  }
  Expected<std::uint64_t> append(const std::string& id, std::uint64_t e, std::string_view j,
                                 const LeaseFence& f = {}) override {
    if (cut_) return down();
    return inner_->append(id, e, j, f);
  }
  Status putSnapshot(const std::string& id, std::uint64_t r, std::string_view s, const LeaseFence& f = {}) override {
    if (cut_) return down();
    return inner_->putSnapshot(id, r, s, f);
  }
  Expected<std::uint64_t> compactJournal(const std::string& id, std::uint64_t t, const LeaseFence& f = {}) override {
    if (cut_) return down();
    return inner_->compactJournal(id, t, f);
  }
  Expected<SessionLease> claimLease(const std::string& id, const std::string& n, std::chrono::milliseconds t) override {
    if (cut_) return down();
    return inner_->claimLease(id, n, t);
  }
  Expected<SessionLease> renewLease(const std::string& id, const LeaseFence& f, std::chrono::milliseconds t) override {
    if (cut_) return down();
    return inner_->renewLease(id, f, t);
  }
  Status releaseLease(const std::string& id, const LeaseFence& f) override {
    if (cut_) return down();
    return inner_->releaseLease(id, f);
  }
  Expected<std::optional<SessionLease>> currentLease(const std::string& id) override {
    if (cut_) return down();
    return inner_->currentLease(id);
  }

 private:
  static Status down() { return unavailable("connection to the store cut (test)"); }
  std::shared_ptr<SessionStore> inner_;
  std::atomic<bool> cut_{false};
};

// What a subscriber was told.
struct Watcher {
  std::mutex mu;
  std::string moved;  // on_moved's reason
  std::atomic<bool> was_moved{false};
  Subscriber subscriber() {
    Subscriber s;
    s.on_moved = [this](const std::string& reason) {
      std::lock_guard<std::mutex> lock(mu);
      moved = reason;
      was_moved = true;
    };
    return s;
  }
};

uint64_t storedRevision(SessionStore& store, const std::string& id) {
  auto rec = store.loadSession(id);
  EXPECT_TRUE(rec) << rec.status().toString();
  return rec ? rec->last_revision : 0;
}

TEST(SessionLease, ANodeReplacedUnderItsNodeIdStopsWritingAtItsNextEdit) {
  // A restarted node under the same stable id (a StatefulSet pod) claims the session again while
  // the old process still has it in memory, believing its lease valid: the fence, not a timer, stops
  // the old one. No waiting involved.
  Fixture f;
  ASSERT_TRUE(f.store);
  SessionManager old_process(f.store, node("node-1"));
  auto s = old_process.create(f.obj, "obj");
  ASSERT_TRUE(s) << s.status().toString();
  const std::string id = (*s)->id();
  Watcher watcher;
  (*s)->subscribe(watcher.subscriber());
  ASSERT_TRUE((*s)->edit(stickerEdit(1))) << "the first edit";
  ASSERT_EQ(storedRevision(*f.store, id), 1u);

  SessionManager new_process(f.store, node("node-1"));
  auto taken = new_process.get(id);
  ASSERT_TRUE(taken) << taken.status().toString();
  EXPECT_EQ((*taken)->revision(), 1u);

  auto refused = (*s)->edit(stickerEdit(2));
  ASSERT_FALSE(refused);
  EXPECT_TRUE(isLeaseRefusal(refused.status())) << refused.status().toString();
  EXPECT_TRUE(watcher.was_moved) << "the old process's subscribers are told to reconnect";
  EXPECT_EQ(old_process.liveSessions(), 0u);
  EXPECT_EQ(old_process.leasesLost(), 1u);
  EXPECT_EQ(storedRevision(*f.store, id), 1u) << "nothing of the refused edit was written";
  // Its later edits are refused at once, without reaching the store.
  EXPECT_TRUE(isLeaseRefusal((*s)->edit(stickerEdit(3)).status()));

  auto ack = (*taken)->edit(stickerEdit(2));
  ASSERT_TRUE(ack) << ack.status().toString();
  EXPECT_EQ(ack->revision, 2u);
  EXPECT_EQ(storedRevision(*f.store, id), 2u);
}

TEST(SessionLease, ANodeCutOffFromTheStoreStopsServingBeforeItsLeaseExpires) {
  Fixture f;
  ASSERT_TRUE(f.store);
  auto cuttable = std::make_shared<CuttableStore>(f.store);
  SessionManager a(cuttable, node("node-a", 1000ms));
  auto s = a.create(f.obj, "obj");
  ASSERT_TRUE(s) << s.status().toString();
  const std::string id = (*s)->id();
  Watcher watcher;
  (*s)->subscribe(watcher.subscriber());
  ASSERT_TRUE((*s)->edit(stickerEdit(1)));

  cuttable->cut(true);
  const auto deadline = std::chrono::steady_clock::now() + 10s;
  while (!watcher.was_moved && std::chrono::steady_clock::now() < deadline) std::this_thread::sleep_for(5ms);
  ASSERT_TRUE(watcher.was_moved) << "node-a did not give the session up within 10 s";
  // At that moment node-a's lease is still valid on the store's clock: nobody can have taken over
  // yet, so node-a stopped serving before another node could start.
  auto lease = f.store->currentLease(id);
  ASSERT_TRUE(lease && lease->has_value()) << lease.status().toString();
  EXPECT_EQ((*lease)->owner, "node-a");
  EXPECT_GT((*lease)->expires_ms, (*lease)->store_now_ms);
  EXPECT_EQ(a.liveSessions(), 0u);

  // node-b: refused while the lease runs, then claims it once it expired.
  SessionManager b(f.store, node("node-b"));
  Expected<std::shared_ptr<LiveSession>> taken = b.get(id);
  while (!taken && isLeaseRefusal(taken.status()) && std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(20ms);
    taken = b.get(id);
  }
  ASSERT_TRUE(taken) << taken.status().toString();
  auto ack = (*taken)->edit(stickerEdit(2));
  ASSERT_TRUE(ack) << ack.status().toString();
  EXPECT_EQ(ack->revision, 2u);

  // node-a's connection comes back: its old session object still writes nothing.
  cuttable->cut(false);
  EXPECT_TRUE(isLeaseRefusal((*s)->edit(stickerEdit(3)).status()));
  EXPECT_EQ(storedRevision(*f.store, id), 2u);
  // And node-a's manager does not get it back while node-b holds it.
  auto again = a.get(id);
  ASSERT_FALSE(again);
  EXPECT_TRUE(isLeaseRefusal(again.status())) << again.status().toString();
}

TEST(SessionLease, ASessionHeldByAnotherNodeIs503OwnedByAnotherNodeOverRest) {
  Fixture f;
  ASSERT_TRUE(f.store);
  SessionManager a(f.store, node("node-a"));
  auto s = a.create(f.obj, "obj");
  ASSERT_TRUE(s) << s.status().toString();
  SessionManager b(f.store, node("node-b"));
  Api api(b, {});
  Request req{http::verb::get, "/v1/sessions/" + (*s)->id(), 11};
  auto res = std::get<Response>(api.handle(req));
  EXPECT_EQ(res.result_int(), 503u);
  EXPECT_EQ(res[http::field::retry_after], "1");
  const json problem = json::parse(res.body());
  EXPECT_EQ(problem["type"], kProblemOwnedByAnotherNode);
  EXPECT_NE(problem["detail"].get<std::string>().find("'node-a'"), std::string::npos) << res.body();
  Request edit{http::verb::post, "/v1/sessions/" + (*s)->id() + "/undo", 11};
  EXPECT_EQ(std::get<Response>(api.handle(edit)).result_int(), 503u);
  EXPECT_EQ(storedRevision(*f.store, (*s)->id()), 0u);
}

}  // namespace
}  // namespace flexi::server
