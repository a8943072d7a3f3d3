// The store from many threads at once: the server's worker pool calls it this way.

#include <gtest/gtest.h>
#include <sqlite3.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <filesystem>
#include <latch>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "server/store/sha256.h"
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

TEST(SqliteStoreConcurrency, PutAssetRacingTheDeletionOfItsLastSessionStaysConsistent) {
  // Each round: session r<k> is the only user of bytes X; one thread deletes it (collecting X: row,
  // commit, then unlink) while another puts X again after a random delay, so that the put's row
  // lookup, file check, write and insert land all over the deletion. Whatever the order, X must
  // end stored completely (row, file, bytes) or not at all (no row, no file).
  TempDir dir;
  auto opened = openSqliteStore(dir.str());
  ASSERT_TRUE(opened) << opened.status().toString();
  SessionStore& store = **opened;
  const std::string bytes(4096, 'x');  // small: the put's hashing adds little to its delay
  const std::string id = sha256Hex(bytes);
  const std::filesystem::path file = dir.path() / "assets" / id;
  sqlite3* db = nullptr;  // to look at the row beside the store
  ASSERT_EQ(sqlite3_open_v2((dir.path() / kSqliteDatabaseFileName).c_str(), &db, SQLITE_OPEN_READONLY, nullptr),
            SQLITE_OK);
  sqlite3_stmt* row_query = nullptr;
  ASSERT_EQ(sqlite3_prepare_v2(db, "SELECT 1 FROM assets WHERE id = ?1", -1, &row_query, nullptr), SQLITE_OK);
  sqlite3_bind_text(row_query, 1, id.c_str(), -1, SQLITE_TRANSIENT);
  auto rowExists = [&] {
    const int rc = sqlite3_step(row_query);
    sqlite3_reset(row_query);
    EXPECT_TRUE(rc == SQLITE_ROW || rc == SQLITE_DONE) << sqlite3_errmsg(db);
    return rc == SQLITE_ROW;
  };

  // How long a collecting deletion takes here (the median of a few), to spread the put's start
  // around its end, where the commit and the unlink are: with the put's row insert not checking
  // for the file, this test fails within about a hundred rounds.
  std::vector<long> delete_us;
  for (int k = 0; k < 5; ++k) {
    const std::string session = cat({"calibrate", std::to_string(k)});
    ASSERT_TRUE(store.putAsset(bytes, "a/b"));
    ASSERT_TRUE(store.createSession(session, "{}"));
    ASSERT_TRUE(store.addAssetRefs(session, {id}));
    const auto t0 = std::chrono::steady_clock::now();
    ASSERT_TRUE(store.deleteSession(session));
    delete_us.push_back(static_cast<long>(
        std::chrono::duration_cast<std::chrono::microseconds>(std::chrono::steady_clock::now() - t0).count()));
    ASSERT_FALSE(store.hasAsset(id));
  }
  std::sort(delete_us.begin(), delete_us.end());
  const long median_us = std::max<long>(delete_us[2], 10);

  std::mt19937 rng(12345);
  std::uniform_int_distribution<long> delay_us(median_us / 2, 3 * median_us / 2);
  constexpr int kRounds = 200;
  int ended_stored = 0;
  for (int round = 0; round < kRounds; ++round) {
    SCOPED_TRACE(cat({"round ", std::to_string(round)}));
    const std::string session = cat({"r", std::to_string(round)});
    ASSERT_TRUE(store.createSession(session, "{}"));
    // X is stored (maybe again: the previous round may have ended without it) and used only here.
    ASSERT_TRUE(store.putAsset(bytes, "a/b"));
    ASSERT_TRUE(store.addAssetRefs(session, {id}));
    const auto put_delay = std::chrono::microseconds(delay_us(rng));
    Status deleted;
    Expected<std::string> put = Status(StatusCode::kIoError, "unset");
    std::latch start(2);
    std::thread deleter([&] {
      start.arrive_and_wait();
      deleted = store.deleteSession(session);
    });
    std::thread putter([&] {
      start.arrive_and_wait();
      std::this_thread::sleep_for(put_delay);
      put = store.putAsset(bytes, "a/b");
    });
    deleter.join();
    putter.join();
    ASSERT_TRUE(deleted) << deleted.toString();
    ASSERT_TRUE(put) << put.status().toString();
    ASSERT_EQ(*put, id);
    const bool row = rowExists();
    const bool has_file = std::filesystem::exists(file);
    ASSERT_EQ(row, has_file) << (row ? "a row without its file" : "a file without its row");
    ASSERT_EQ(store.hasAsset(id), row);
    Expected<Asset> got = store.getAsset(id);
    if (row) {
      ASSERT_TRUE(got) << got.status().toString();
      ASSERT_TRUE(got->bytes == bytes);
      ++ended_stored;
    } else {
      ASSERT_EQ(got.status().code(), StatusCode::kNotFound) << got.status().toString();
    }
  }
  sqlite3_finalize(row_query);
  sqlite3_close(db);
  // Both outcomes happen: otherwise the rounds did not race (the put came always before or always after).
  EXPECT_GT(ended_stored, 0);
  EXPECT_LT(ended_stored, kRounds);
  std::size_t temp_files = 0;
  for (const auto& e : std::filesystem::directory_iterator(dir.path() / "assets"))
    temp_files += e.path().filename().string().size() != 64u;
  EXPECT_EQ(temp_files, 0u);
}

}  // namespace
}  // namespace flexi::server
