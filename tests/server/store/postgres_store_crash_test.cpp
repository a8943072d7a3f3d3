// "Acknowledged means durable" on PostgreSQL, from both ends:
//  - the writer dies: a child process appends (with snapshots and compactions) and reports each
//    acknowledgement through a pipe; the parent SIGKILLs it at a random point, reconnects and
//    checks that everything acknowledged is there, without gaps;
//  - the server dies: `pg_ctl restart -m immediate` (no shutdown checkpoint: WAL recovery, as after
//    a crash) while one store appends; the store reports errors while the server is gone, then
//    goes on by itself, and no acknowledged edit is lost.
// Both need the throwaway server of with_postgres.sh (FLEXI_TEST_POSTGRES, and for the restart
// FLEXI_TEST_POSTGRES_RESTART); they skip without it.

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <cstdint>
#include <cstdlib>
#include <mutex>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "server/store/postgres_store.h"
#include "tests/server/store/crash_test_util.h"
#include "tests/server/store/postgres_test_util.h"
#include "tests/server/store/store_test_util.h"

namespace flexi::server {
namespace {

using testing::cat;
using testing::TempSchema;

std::string editFor(std::uint64_t revision) { return cat({R"({"op":"move","rev":)", std::to_string(revision)}) + "}"; }
std::string snapshotFor(std::uint64_t revision) {
  std::string s = cat({"snapshot@", std::to_string(revision), ":"});
  s.append(64 * 1024, static_cast<char>('a' + revision % 26));
  return s;
}

PostgresStoreOptions optionsFor(const TempSchema& schema) {
  PostgresStoreOptions o;
  o.schema = schema.name();
  o.pool_size = 2;
  o.connect_timeout_s = 2;
  return o;
}

/// The journal is a gap-free suffix ending at last_revision that, with the snapshot, reaches back to
/// revision 1; every entry holds editFor(its revision) and the snapshot snapshotFor(its revision).
void expectWholeHistory(const SessionRecord& rec) {
  const std::uint64_t snap = rec.snapshot ? rec.snapshot->revision : 0;
  if (rec.snapshot) {
    EXPECT_EQ(rec.snapshot->state_json, snapshotFor(snap)) << "a torn or foreign snapshot";
    EXPECT_LE(snap, rec.last_revision);
  }
  const std::uint64_t first = rec.journal.empty() ? rec.last_revision + 1 : rec.journal.front().revision;
  ASSERT_LE(first, snap + 1) << "entries neither in the snapshot nor in the journal";
  ASSERT_EQ(rec.journal.size(), rec.last_revision + 1 - first);
  for (std::size_t i = 0; i < rec.journal.size(); ++i) {
    ASSERT_EQ(rec.journal[i].revision, first + i);
    ASSERT_EQ(rec.journal[i].edit_json, editFor(first + i));
  }
}

TEST(PostgresStoreCrash, AcknowledgedEditsSurviveKill9OfTheWriter) {
  const std::string conninfo = testing::testPostgresConninfo();
  if (conninfo.empty()) GTEST_SKIP() << testing::kNoPostgresReason;
  TempSchema schema(conninfo);
  {
    auto store = openPostgresStore(conninfo, optionsFor(schema));
    ASSERT_TRUE(store) << store.status().toString();
    ASSERT_TRUE((*store)->createSession("s", "{}"));
  }  // no connection of the parent is open across the fork
  std::random_device rd;
  const unsigned seed = rd();
  SCOPED_TRACE(cat({"seed ", std::to_string(seed)}));
  std::mt19937 rng(seed);
  std::uniform_int_distribution<std::size_t> kill_after(10, 60);
  constexpr std::uint64_t kEvery = 4;  // a snapshot and a compaction after every fourth append

  std::uint64_t start = 0;
  for (int round = 0; round < 3; ++round) {
    const std::size_t n = kill_after(rng);
    SCOPED_TRACE(cat({"round ", std::to_string(round)}) + cat({", kill after ", std::to_string(n)}));
    const std::vector<std::uint64_t> acked = testing::runAndKill(n, [&](int out) {
      auto store = openPostgresStore(conninfo, optionsFor(schema));
      if (!store) return 2;
      for (std::uint64_t r = start;; ++r) {
        Expected<std::uint64_t> rev = (*store)->append("s", r, editFor(r + 1));
        if (!rev || *rev != r + 1) return 3;
        if (!testing::writeAll(out, &*rev, sizeof(*rev))) return 4;  // acknowledged only now
        if (*rev % kEvery != 0) continue;
        if (!(*store)->putSnapshot("s", *rev, snapshotFor(*rev))) return 5;
        if (!(*store)->compactJournal("s", *rev)) return 6;
      }
    });
    ASSERT_GE(acked.size(), n);
    for (std::size_t i = 0; i < acked.size(); ++i) ASSERT_EQ(acked[i], start + i + 1);

    auto store = openPostgresStore(conninfo, optionsFor(schema));
    ASSERT_TRUE(store) << store.status().toString();
    Expected<SessionRecord> rec = (*store)->loadSession("s");
    ASSERT_TRUE(rec) << rec.status().toString();
    // Every acknowledged revision is there; at most the one in flight at the kill is extra.
    ASSERT_GE(rec->last_revision, acked.back());
    EXPECT_LE(rec->last_revision, acked.back() + 1);
    ASSERT_NO_FATAL_FAILURE(expectWholeHistory(*rec));
    start = rec->last_revision;
  }
}

TEST(PostgresStoreRestart, ImmediateRestartMidRunLosesNoAcknowledgedEdit) {
  const std::string conninfo = testing::testPostgresConninfo();
  const char* restart = std::getenv("FLEXI_TEST_POSTGRES_RESTART");
  if (conninfo.empty() || !restart || !*restart)
    GTEST_SKIP()
        << "FLEXI_TEST_POSTGRES and FLEXI_TEST_POSTGRES_RESTART are set by tests/server/store/with_postgres.sh";
  TempSchema schema(conninfo);
  auto opened = openPostgresStore(conninfo, optionsFor(schema));
  ASSERT_TRUE(opened) << opened.status().toString();
  SessionStore& store = **opened;
  ASSERT_TRUE(store.createSession("s", "{}"));

  // One writer: append on the revision it knows; on an I/O error (server gone) wait and retry the
  // same revision; on kFailedPrecondition (the append in flight when the server went had committed
  // after all) reload the revision, as the application does.
  std::mutex mu;
  std::vector<std::uint64_t> acked;
  std::atomic<bool> restarted{false}, stop{false};
  std::atomic<int> io_errors{0}, other_errors{0}, in_doubt{0}, acked_after_restart{0};
  std::string first_error;
  std::thread writer([&] {
    std::uint64_t known = 0;
    while (!stop) {
      Expected<std::uint64_t> rev = store.append("s", known, editFor(known + 1));
      if (rev) {
        known = *rev;
        std::lock_guard lock(mu);
        acked.push_back(*rev);
        if (restarted) ++acked_after_restart;
        continue;
      }
      if (rev.status().code() == StatusCode::kFailedPrecondition) {
        Expected<SessionRecord> rec = store.loadSession("s");
        if (rec) {
          ++in_doubt;
          known = rec->last_revision;
          continue;
        }
      }
      if (rev.status().code() == StatusCode::kIoError || rev.status().code() == StatusCode::kUnavailable) {
        if (io_errors++ == 0) {
          std::lock_guard lock(mu);
          first_error = rev.status().message();
        }
      } else if (rev.status().code() != StatusCode::kFailedPrecondition) {
        ++other_errors;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
  });
  auto ackedCount = [&] {
    std::lock_guard lock(mu);
    return acked.size();
  };
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(30);
  while (ackedCount() < 20 && std::chrono::steady_clock::now() < deadline)
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  const int rc = std::system(restart);  // returns once the server accepts connections again
  restarted = true;
  while (acked_after_restart < 20 && std::chrono::steady_clock::now() < deadline)
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  stop = true;
  writer.join();
  ASSERT_EQ(rc, 0) << "the restart command failed: " << restart;

  EXPECT_GE(io_errors, 1) << "the writer never noticed the restart";
  EXPECT_EQ(other_errors, 0);
  EXPECT_GE(acked_after_restart, 20) << "the store did not recover by itself; first error: " << first_error;
  EXPECT_NE(first_error.find("PostgreSQL"), std::string::npos) << first_error;
  RecordProperty("io_errors", io_errors.load());
  RecordProperty("in_doubt", in_doubt.load());

  // Through the same store and through a fresh one: every acknowledged revision is there.
  for (int view = 0; view < 2; ++view) {
    Expected<std::unique_ptr<SessionStore>> fresh =
        view == 0 ? Expected<std::unique_ptr<SessionStore>>(nullptr) : openPostgresStore(conninfo, optionsFor(schema));
    ASSERT_TRUE(fresh) << fresh.status().toString();
    SessionStore& s = view == 0 ? store : **fresh;
    Expected<SessionRecord> rec = s.loadSession("s");
    ASSERT_TRUE(rec) << rec.status().toString();
    ASSERT_FALSE(acked.empty());
    EXPECT_GE(rec->last_revision, acked.back());
    ASSERT_NO_FATAL_FAILURE(expectWholeHistory(*rec));
    for (std::uint64_t r : acked) ASSERT_LE(r, rec->last_revision);
  }
}

}  // namespace
}  // namespace flexi::server
