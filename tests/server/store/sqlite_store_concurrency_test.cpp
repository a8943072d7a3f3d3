// The store from many threads at once: the server's worker pool calls it this way.

#include <gtest/gtest.h>

#include <atomic>
#include <latch>
#include <string>
#include <thread>
#include <vector>

#include "server/store/sqlite_store.h"
#include "tests/server/store/store_test_util.h"

namespace flexi::server {
namespace {

using testing::cat;
using testing::TempDir;

std::string sessionName(int t) {
  std::string s = "s";  // appended: `sessionName(t)` trips GCC 12's false -Wrestrict
  s += std::to_string(t);
  return s;
}

TEST(SqliteStoreConcurrency, EightThreadsEightSessionsWithReaders) {
  TempDir dir;
  auto opened = openSqliteStore(dir.str());
  ASSERT_TRUE(opened) << opened.status().toString();
  SessionStore& store = **opened;
  constexpr int kThreads = 8;
  constexpr std::uint64_t kEdits = 25;
  for (int t = 0; t < kThreads; ++t) ASSERT_TRUE(store.createSession(sessionName(t), "{}"));

  std::atomic<int> failures{0};
  std::atomic<bool> writers_done{false};
  std::latch start(kThreads + 2);
  std::vector<std::thread> threads;
  for (int t = 0; t < kThreads; ++t) {
    threads.emplace_back([&, t] {
      const std::string id = sessionName(t);
      start.arrive_and_wait();
      for (std::uint64_t r = 0; r < kEdits; ++r) {
        Expected<std::uint64_t> rev = store.append(id, r, id + cat({":", std::to_string(r + 1)}));
        if (!rev || *rev != r + 1) ++failures;
        if (r == 10 && !store.putSnapshot(id, 5, "snap")) ++failures;
      }
    });
  }
  // Readers racing the writers: every load is a consistent state (journal matches last_revision).
  std::atomic<int> loads{0};
  for (int k = 0; k < 2; ++k) {
    threads.emplace_back([&, k] {
      start.arrive_and_wait();
      while (!writers_done) {
        Expected<SessionRecord> rec = store.loadSession(sessionName(loads % kThreads));
        if (!rec || rec->journal.size() != rec->last_revision) ++failures;
        if (k == 1 && !store.listSessions()) ++failures;
        ++loads;
      }
    });
  }
  for (int t = 0; t < kThreads; ++t) threads[t].join();
  writers_done = true;
  for (std::size_t t = kThreads; t < threads.size(); ++t) threads[t].join();
  EXPECT_EQ(failures, 0);
  EXPECT_GT(loads, 0);

  for (int t = 0; t < kThreads; ++t) {
    const std::string id = sessionName(t);
    Expected<SessionRecord> rec = store.loadSession(id);
    ASSERT_TRUE(rec) << rec.status().toString();
    ASSERT_EQ(rec->journal.size(), kEdits);
    for (std::uint64_t r = 0; r < kEdits; ++r) {
      EXPECT_EQ(rec->journal[r].revision, r + 1);
      EXPECT_EQ(rec->journal[r].edit_json, id + cat({":", std::to_string(r + 1)}));
    }
    ASSERT_TRUE(rec->snapshot);
    EXPECT_EQ(rec->snapshot->revision, 5u);
  }
}

TEST(SqliteStoreConcurrency, ExactlyOneOfTwoRacersWins) {
  TempDir dir;
  auto opened = openSqliteStore(dir.str());
  ASSERT_TRUE(opened) << opened.status().toString();
  SessionStore& store = **opened;
  ASSERT_TRUE(store.createSession("race", "{}"));
  constexpr std::uint64_t kRounds = 20;
  for (std::uint64_t round = 0; round < kRounds; ++round) {
    std::latch start(2);
    Expected<std::uint64_t> results[2] = {Status(StatusCode::kIoError, "unset"), Status(StatusCode::kIoError, "unset")};
    std::thread racers[2];
    for (int k = 0; k < 2; ++k)
      racers[k] = std::thread([&, k] {
        start.arrive_and_wait();
        results[k] = store.append("race", round, cat({"racer ", std::to_string(k)}));
      });
    for (auto& t : racers) t.join();
    const int wins = static_cast<int>(results[0].hasValue()) + static_cast<int>(results[1].hasValue());
    ASSERT_EQ(wins, 1) << "round " << round << ": " << results[0].status().toString() << " / "
                       << results[1].status().toString();
    const Expected<std::uint64_t>& winner = results[0] ? results[0] : results[1];
    const Expected<std::uint64_t>& loser = results[0] ? results[1] : results[0];
    EXPECT_EQ(*winner, round + 1);
    EXPECT_EQ(loser.status().code(), StatusCode::kFailedPrecondition);
    EXPECT_NE(loser.status().message().find(cat({"current revision is ", std::to_string(round + 1)})),
              std::string::npos)
        << loser.status().toString();
  }
  Expected<SessionRecord> rec = store.loadSession("race");
  ASSERT_TRUE(rec);
  EXPECT_EQ(rec->last_revision, kRounds);
  EXPECT_EQ(rec->journal.size(), kRounds);
}

TEST(SqliteStoreConcurrency, RetryingWritersLoseNoUpdate) {
  // Eight clients of one session, each: read the revision, append on it, retry when beaten.
  TempDir dir;
  auto opened = openSqliteStore(dir.str());
  ASSERT_TRUE(opened) << opened.status().toString();
  SessionStore& store = **opened;
  ASSERT_TRUE(store.createSession("shared", "{}"));
  constexpr int kThreads = 8;
  constexpr int kEach = 8;
  std::atomic<int> errors{0};
  std::atomic<int> conflicts{0};
  std::latch start(kThreads);
  std::vector<std::thread> threads;
  for (int t = 0; t < kThreads; ++t)
    threads.emplace_back([&, t] {
      start.arrive_and_wait();
      for (int done = 0; done < kEach;) {
        Expected<SessionRecord> rec = store.loadSession("shared");
        if (!rec) {
          ++errors;
          return;
        }
        Expected<std::uint64_t> rev =
            store.append("shared", rec->last_revision, std::to_string(t) + cat({":", std::to_string(done)}));
        if (rev) {
          ++done;
        } else if (rev.status().code() == StatusCode::kFailedPrecondition) {
          ++conflicts;
        } else {
          ++errors;
          return;
        }
      }
    });
  for (auto& t : threads) t.join();
  EXPECT_EQ(errors, 0);
  Expected<SessionRecord> rec = store.loadSession("shared");
  ASSERT_TRUE(rec);
  ASSERT_EQ(rec->journal.size(), static_cast<std::size_t>(kThreads * kEach));
  std::vector<int> next(kThreads, 0);  // each thread's edits appear once each, in its order
  for (std::size_t i = 0; i < rec->journal.size(); ++i) {
    EXPECT_EQ(rec->journal[i].revision, i + 1);
    const std::string& e = rec->journal[i].edit_json;
    const int t = std::stoi(e.substr(0, e.find(':')));
    EXPECT_EQ(e, std::to_string(t) + cat({":", std::to_string(next[t])}));
    ++next[t];
  }
  for (int t = 0; t < kThreads; ++t) EXPECT_EQ(next[t], kEach);
}

TEST(SqliteStoreConcurrency, SameAssetFromManyThreads) {
  TempDir dir;
  auto opened = openSqliteStore(dir.str());
  ASSERT_TRUE(opened) << opened.status().toString();
  SessionStore& store = **opened;
  const std::string bytes(1 << 20, 'z');
  std::latch start(8);
  std::vector<std::string> ids(8);
  std::vector<std::thread> threads;
  for (int t = 0; t < 8; ++t)
    threads.emplace_back([&, t] {
      start.arrive_and_wait();
      Expected<std::string> id = store.putAsset(t % 2 ? bytes : bytes + "other", "a/b");
      ids[t] = id ? *id : id.status().toString();
    });
  for (auto& t : threads) t.join();
  for (int t = 2; t < 8; ++t) EXPECT_EQ(ids[t], ids[t % 2]);
  EXPECT_NE(ids[0], ids[1]);
  std::size_t files = 0;
  for (const auto& e : std::filesystem::directory_iterator(dir.path() / "assets")) {
    ++files;
    EXPECT_EQ(e.path().filename().string().size(), 64u) << e.path();  // no temp file left behind
  }
  EXPECT_EQ(files, 2u);
  for (int t = 0; t < 2; ++t) EXPECT_TRUE(store.getAsset(ids[t])) << ids[t];
}

}  // namespace
}  // namespace flexi::server
