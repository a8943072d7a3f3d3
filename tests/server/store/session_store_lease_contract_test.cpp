// The lease part of the SessionStore contract (session_store.h "Ownership"), once per backend like
// session_store_contract_test.cpp: claims, renewals, releases, steals after expiry, and the fence
// every journal append, snapshot and compaction is checked against. Two store objects on one
// backend play two nodes (two server processes); the races are forced by ordering the calls (a
// claim that completed before the stale write), never by timing.

#include <gtest/gtest.h>

#include <chrono>
#include <string>
#include <thread>

#include "tests/server/store/store_backends.h"

namespace flexi::server {
namespace {

using namespace std::chrono_literals;
using testing::Backend;

class SessionStoreLeaseContract : public testing::SessionStoreContract {};

LeaseFence fenceOf(const SessionLease& lease) { return LeaseFence{lease.owner, lease.epoch}; }

// Waits (at most 10 s) until the session's lease has expired on the store's own clock.
void waitUntilExpired(SessionStore& store, const std::string& id) {
  const auto deadline = std::chrono::steady_clock::now() + 10s;
  for (;;) {
    Expected<std::optional<SessionLease>> lease = store.currentLease(id);
    ASSERT_TRUE(lease) << lease.status().toString();
    ASSERT_TRUE(lease->has_value());
    if ((*lease)->expires_ms <= (*lease)->store_now_ms) return;
    ASSERT_LT(std::chrono::steady_clock::now(), deadline) << "the lease did not expire within 10 s";
    std::this_thread::sleep_for(20ms);
  }
}

TEST_P(SessionStoreLeaseContract, ClaimRenewReleaseAndEpochsOnlyGrow) {
  auto a = open();
  auto b = open();
  ASSERT_TRUE(a && b);
  ASSERT_TRUE(a->createSession("s", "{}"));
  Expected<std::optional<SessionLease>> none = a->currentLease("s");
  ASSERT_TRUE(none) << none.status().toString();
  EXPECT_FALSE(none->has_value());

  Expected<SessionLease> first = a->claimLease("s", "node-a", 60s);
  ASSERT_TRUE(first) << first.status().toString();
  EXPECT_EQ(first->owner, "node-a");
  EXPECT_EQ(first->epoch, 1u);
  EXPECT_GE(first->expires_ms, first->store_now_ms + 59'000);

  // Held by node-a: node-b is refused with who holds it, and until when.
  Expected<SessionLease> refused = b->claimLease("s", "node-b", 60s);
  ASSERT_FALSE(refused);
  EXPECT_TRUE(isLeaseRefusal(refused.status())) << refused.status().toString();
  EXPECT_NE(refused.status().message().find("owned by another node ('node-a', epoch 1) until "), std::string::npos)
      << refused.status().message();

  // node-a claiming again (a restart under the same node id) gets a new epoch.
  Expected<SessionLease> again = a->claimLease("s", "node-a", 60s);
  ASSERT_TRUE(again) << again.status().toString();
  EXPECT_EQ(again->epoch, 2u);

  Expected<SessionLease> renewed = a->renewLease("s", fenceOf(*again), 120s);
  ASSERT_TRUE(renewed) << renewed.status().toString();
  EXPECT_EQ(renewed->epoch, 2u);
  EXPECT_GE(renewed->expires_ms, renewed->store_now_ms + 119'000);
  Expected<SessionLease> stale_renewal = a->renewLease("s", fenceOf(*first), 60s);
  ASSERT_FALSE(stale_renewal);
  EXPECT_TRUE(isLeaseRefusal(stale_renewal.status())) << stale_renewal.status().toString();

  // Released: node-b may claim at once, and the epoch goes on from where it was.
  ASSERT_EQ(a->releaseLease("s", fenceOf(*again)).toString(), "ok");
  EXPECT_EQ(a->releaseLease("s", fenceOf(*again)).toString(), "ok");  // nothing left to give up
  Expected<SessionLease> taken = b->claimLease("s", "node-b", 60s);
  ASSERT_TRUE(taken) << taken.status().toString();
  EXPECT_EQ(taken->owner, "node-b");
  EXPECT_EQ(taken->epoch, 3u);
  Expected<std::optional<SessionLease>> current = a->currentLease("s");
  ASSERT_TRUE(current && current->has_value());
  EXPECT_EQ((*current)->owner, "node-b");
  EXPECT_EQ((*current)->epoch, 3u);
  // A release under a lost lease changes nothing.
  EXPECT_EQ(a->releaseLease("s", fenceOf(*again)).toString(), "ok");
  EXPECT_FALSE(a->claimLease("s", "node-a", 60s));
}

TEST_P(SessionStoreLeaseContract, StealAfterExpiryGivesAHigherEpochAndTheOldHolderCannotRenew) {
  auto a = open();
  auto b = open();
  ASSERT_TRUE(a && b);
  ASSERT_TRUE(a->createSession("s", "{}"));
  Expected<SessionLease> la = a->claimLease("s", "node-a", 300ms);
  ASSERT_TRUE(la) << la.status().toString();
  waitUntilExpired(*b, "s");
  Expected<SessionLease> lb = b->claimLease("s", "node-b", 60s);
  ASSERT_TRUE(lb) << lb.status().toString();
  EXPECT_EQ(lb->epoch, la->epoch + 1);
  Expected<SessionLease> lost = a->renewLease("s", fenceOf(*la), 60s);
  ASSERT_FALSE(lost);
  EXPECT_TRUE(isLeaseRefusal(lost.status())) << lost.status().toString();
  EXPECT_NE(lost.status().message().find("'node-b'"), std::string::npos) << lost.status().message();
}

TEST_P(SessionStoreLeaseContract, ExpiredButNotStolenLeaseRenewsAndOnlyThenWritesAgain) {
  auto a = open();
  ASSERT_TRUE(a);
  ASSERT_TRUE(a->createSession("s", "{}"));
  Expected<SessionLease> la = a->claimLease("s", "node-a", 300ms);
  ASSERT_TRUE(la) << la.status().toString();
  ASSERT_TRUE(a->append("s", 0, "e1", fenceOf(*la)));
  waitUntilExpired(*a, "s");
  // Expired: the holder itself may not write until it renewed.
  Expected<std::uint64_t> late = a->append("s", 1, "e2", fenceOf(*la));
  ASSERT_FALSE(late);
  EXPECT_TRUE(isLeaseRefusal(late.status())) << late.status().toString();
  ASSERT_TRUE(a->renewLease("s", fenceOf(*la), 60s));
  Expected<std::uint64_t> after = a->append("s", 1, "e2", fenceOf(*la));
  ASSERT_TRUE(after) << after.status().toString();
  EXPECT_EQ(*after, 2u);
}

// The fencing token: once node-b's claim has returned, nothing node-a does under its old lease
// reaches the journal, the snapshot or the compaction, and nothing of it is written.
void expectFencedOff(SessionStore& stale, SessionStore& owner, const LeaseFence& old_fence,
                     const LeaseFence& new_fence) {
  Expected<std::uint64_t> append = stale.append("s", 2, "stale edit", old_fence);
  ASSERT_FALSE(append);
  EXPECT_TRUE(isLeaseRefusal(append.status())) << append.status().toString();
  const Status snapshot = stale.putSnapshot("s", 2, "stale snapshot", old_fence);
  EXPECT_TRUE(isLeaseRefusal(snapshot)) << snapshot.toString();
  Expected<std::uint64_t> compacted = stale.compactJournal("s", 1, old_fence);
  ASSERT_FALSE(compacted);
  EXPECT_TRUE(isLeaseRefusal(compacted.status())) << compacted.status().toString();
  // Unfenced writes are refused too while a node holds the session.
  EXPECT_TRUE(isLeaseRefusal(stale.append("s", 2, "unfenced edit").status()));

  Expected<SessionRecord> rec = owner.loadSession("s");
  ASSERT_TRUE(rec) << rec.status().toString();
  EXPECT_EQ(rec->last_revision, 2u);
  ASSERT_EQ(rec->journal.size(), 2u);  // the compaction deleted nothing
  EXPECT_EQ(rec->journal[1].edit_json, "e2");
  ASSERT_TRUE(rec->snapshot);
  EXPECT_EQ(rec->snapshot->state_json, "snapshot at 1");

  // The new owner writes on from revision 2 (its revision check is the one that matters now).
  Expected<std::uint64_t> next = owner.append("s", 2, "e3", new_fence);
  ASSERT_TRUE(next) << next.status().toString();
  EXPECT_EQ(*next, 3u);
  EXPECT_EQ(owner.putSnapshot("s", 3, "snapshot at 3", new_fence).toString(), "ok");
  Expected<std::uint64_t> compact = owner.compactJournal("s", 3, new_fence);
  ASSERT_TRUE(compact) << compact.status().toString();
  EXPECT_EQ(*compact, 3u);
}

void writeTwoEditsAndASnapshot(SessionStore& store, const LeaseFence& fence) {
  ASSERT_TRUE(store.append("s", 0, "e1", fence));
  ASSERT_EQ(store.putSnapshot("s", 1, "snapshot at 1", fence).toString(), "ok");
  ASSERT_TRUE(store.append("s", 1, "e2", fence));
}

TEST_P(SessionStoreLeaseContract, WritesUnderALeaseStolenAfterExpiryAreRefused) {
  auto a = open();
  auto b = open();
  ASSERT_TRUE(a && b);
  ASSERT_TRUE(a->createSession("s", "{}"));
  Expected<SessionLease> la = a->claimLease("s", "node-a", 400ms);
  ASSERT_TRUE(la) << la.status().toString();
  writeTwoEditsAndASnapshot(*a, fenceOf(*la));
  waitUntilExpired(*b, "s");
  Expected<SessionLease> lb = b->claimLease("s", "node-b", 60s);
  ASSERT_TRUE(lb) << lb.status().toString();
  expectFencedOff(*a, *b, fenceOf(*la), fenceOf(*lb));
}

TEST_P(SessionStoreLeaseContract, WritesOfAProcessReplacedUnderTheSameNodeIdAreRefused) {
  // A node restarted with its stable id (a StatefulSet pod) re-claims at once; a process of the
  // old generation still running (paused, partitioned) holds the previous epoch and is fenced off.
  auto old_process = open();
  auto new_process = open();
  ASSERT_TRUE(old_process && new_process);
  ASSERT_TRUE(old_process->createSession("s", "{}"));
  Expected<SessionLease> old_lease = old_process->claimLease("s", "node-a", 60s);
  ASSERT_TRUE(old_lease) << old_lease.status().toString();
  writeTwoEditsAndASnapshot(*old_process, fenceOf(*old_lease));
  Expected<SessionLease> new_lease = new_process->claimLease("s", "node-a", 60s);
  ASSERT_TRUE(new_lease) << new_lease.status().toString();
  EXPECT_EQ(new_lease->epoch, old_lease->epoch + 1);
  expectFencedOff(*old_process, *new_process, fenceOf(*old_lease), fenceOf(*new_lease));
}

TEST_P(SessionStoreLeaseContract, UnfencedWritesGoOnWhileNobodyHoldsTheSession) {
  auto store = open();
  ASSERT_TRUE(store);
  ASSERT_TRUE(store->createSession("s", "{}"));
  ASSERT_TRUE(store->append("s", 0, "e1"));  // never claimed
  Expected<SessionLease> lease = store->claimLease("s", "node-a", 60s);
  ASSERT_TRUE(lease);
  EXPECT_TRUE(isLeaseRefusal(store->append("s", 1, "e2").status()));
  ASSERT_EQ(store->releaseLease("s", fenceOf(*lease)).toString(), "ok");
  Expected<std::uint64_t> after = store->append("s", 1, "e2");  // released
  ASSERT_TRUE(after) << after.status().toString();
  // A fence naming a lease that is not the current one (released) is refused.
  EXPECT_TRUE(isLeaseRefusal(store->append("s", 2, "e3", fenceOf(*lease)).status()));
  // A wrong revision under a valid fence is the usual revision conflict, not a lease refusal.
  Expected<SessionLease> again = store->claimLease("s", "node-a", 60s);
  ASSERT_TRUE(again);
  Expected<std::uint64_t> conflict = store->append("s", 7, "e3", fenceOf(*again));
  ASSERT_FALSE(conflict);
  EXPECT_EQ(conflict.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_FALSE(isLeaseRefusal(conflict.status())) << conflict.status().toString();
}

TEST_P(SessionStoreLeaseContract, UnknownSessionsAndBadArguments) {
  auto store = open();
  ASSERT_TRUE(store);
  EXPECT_EQ(store->claimLease("missing", "node-a", 60s).status().code(), StatusCode::kNotFound);
  EXPECT_EQ(store->renewLease("missing", {"node-a", 1}, 60s).status().code(), StatusCode::kNotFound);
  EXPECT_EQ(store->releaseLease("missing", {"node-a", 1}).code(), StatusCode::kNotFound);
  EXPECT_EQ(store->currentLease("missing").status().code(), StatusCode::kNotFound);
  ASSERT_TRUE(store->createSession("s", "{}"));
  EXPECT_EQ(store->claimLease("s", "", 60s).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(store->claimLease("s", std::string(kMaxNodeIdBytes + 1, 'n'), 60s).status().code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(store->claimLease("s", "node-a", 0ms).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(store->append("s", 0, "e", {"", 3}).status().code(), StatusCode::kInvalidArgument);
  // Deleting the session takes its lease with it.
  ASSERT_TRUE(store->claimLease("s", "node-a", 60s));
  ASSERT_TRUE(store->deleteSession("s"));
  ASSERT_TRUE(store->createSession("s", "{}"));
  Expected<std::optional<SessionLease>> fresh = store->currentLease("s");
  ASSERT_TRUE(fresh);
  EXPECT_FALSE(fresh->has_value());
}

INSTANTIATE_TEST_SUITE_P(Backends, SessionStoreLeaseContract, ::testing::Values(Backend::kSqlite, Backend::kPostgres),
                         [](const ::testing::TestParamInfo<Backend>& info) {
                           return std::string(testing::backendName(info.param));
                         });

}  // namespace
}  // namespace flexi::server
