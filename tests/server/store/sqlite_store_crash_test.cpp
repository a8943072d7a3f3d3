// "Acknowledged means durable" under kill -9: a child process appends (or stores assets, or deletes
// sessions with their assets) and reports each acknowledgement through a pipe; the parent SIGKILLs
// it at a random point, reopens the store and checks that everything acknowledged is there (or, for
// deletions, gone), that the journal has no gap, and that no asset file and row lost each other.

#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <cstdint>
#include <filesystem>
#include <random>
#include <string>
#include <vector>

#include "server/store/sha256.h"
#include "server/store/sqlite_store.h"
#include "tests/server/store/crash_test_util.h"
#include "tests/server/store/store_test_util.h"

namespace flexi::server {
namespace {

namespace fs = std::filesystem;
using testing::cat;
using testing::readValue;
using testing::runAndKill;
using testing::TempDir;
using testing::writeAll;

std::string editFor(std::uint64_t revision) { return cat({R"({"op":"move","rev":)", std::to_string(revision)}) + "}"; }

std::string assetBytes(std::uint64_t i) {
  std::mt19937_64 rng(i);
  std::string s(64 * 1024 + i, '\0');
  for (char& c : s) c = static_cast<char>(rng());
  return s;
}

TEST(SqliteStoreCrash, AcknowledgedAppendsSurviveKill9) {
  TempDir dir;
  {
    auto store = openSqliteStore(dir.str());
    ASSERT_TRUE(store) << store.status().toString();
    ASSERT_TRUE((*store)->createSession("s", "{}"));
  }
  std::random_device rd;
  const unsigned seed = rd();
  SCOPED_TRACE(cat({"seed ", std::to_string(seed)}));
  std::mt19937 rng(seed);
  std::uniform_int_distribution<std::size_t> kill_after(20, 200);

  std::uint64_t start = 0;  // the revision the child continues from
  for (int round = 0; round < 3; ++round) {
    const std::size_t n = kill_after(rng);
    SCOPED_TRACE(cat({"round ", std::to_string(round)}) + cat({", kill after ", std::to_string(n)}));
    const std::vector<std::uint64_t> acked = runAndKill(n, [&](int out) {
      auto store = openSqliteStore(dir.str());
      if (!store) return 2;
      for (std::uint64_t r = start;; ++r) {
        Expected<std::uint64_t> rev = (*store)->append("s", r, editFor(r + 1));
        if (!rev || *rev != r + 1) return 3;
        if (!writeAll(out, &*rev, sizeof(*rev))) return 4;  // acknowledged only now
      }
    });
    ASSERT_GE(acked.size(), n);
    for (std::size_t i = 0; i < acked.size(); ++i) ASSERT_EQ(acked[i], start + i + 1);

    auto store = openSqliteStore(dir.str());
    ASSERT_TRUE(store) << store.status().toString();
    Expected<SessionRecord> rec = (*store)->loadSession("s");
    ASSERT_TRUE(rec) << rec.status().toString();
    // Every acknowledged revision is there; at most the one in flight at the kill is extra.
    ASSERT_GE(rec->last_revision, acked.back());
    EXPECT_LE(rec->last_revision, acked.back() + 1);
    ASSERT_EQ(rec->journal.size(), rec->last_revision);  // a prefix without gaps
    for (std::size_t i = 0; i < rec->journal.size(); ++i) {
      ASSERT_EQ(rec->journal[i].revision, i + 1);
      ASSERT_EQ(rec->journal[i].edit_json, editFor(i + 1));
    }
    start = rec->last_revision;
  }
}

TEST(SqliteStoreCrash, AcknowledgedAssetsSurviveKill9) {
  TempDir dir;
  { ASSERT_TRUE(openSqliteStore(dir.str())); }
  std::random_device rd;
  const unsigned seed = rd();
  SCOPED_TRACE(cat({"seed ", std::to_string(seed)}));
  std::mt19937 rng(seed);
  const std::size_t n = std::uniform_int_distribution<std::size_t>(10, 40)(rng);
  const std::vector<std::uint64_t> acked = runAndKill(n, [&](int out) {
    auto store = openSqliteStore(dir.str());
    if (!store) return 2;
    for (std::uint64_t i = 0;; ++i) {
      if (!(*store)->putAsset(assetBytes(i), "application/octet-stream")) return 3;
      if (!writeAll(out, &i, sizeof(i))) return 4;
    }
  });
  ASSERT_GE(acked.size(), n);
  auto store = openSqliteStore(dir.str());
  ASSERT_TRUE(store) << store.status().toString();
  for (std::uint64_t i : acked) {
    const std::string bytes = assetBytes(i);
    const std::string id = sha256Hex(bytes);
    ASSERT_TRUE((*store)->hasAsset(id)) << i;
    Expected<Asset> a = (*store)->getAsset(id);
    ASSERT_TRUE(a) << a.status().toString();
    ASSERT_TRUE(a->bytes == bytes) << i;
    EXPECT_EQ(a->media_type, "application/octet-stream") << i;  // the child's put came first
  }
  // The temp file of the write the kill interrupted (if any) was cleaned up by the reopen.
  for (const auto& e : fs::directory_iterator(dir.path() / "assets"))
    EXPECT_NE(e.path().filename().string().rfind(".tmp-", 0), 0u) << e.path();
}

TEST(SqliteStoreCrash, DeletedSessionsAssetsNeitherDangleNorComeBackAfterKill9) {
  // The child creates sessions that each use a fresh asset and a shared one, deletes each again
  // (collecting the fresh asset: rows, commit, unlink), and acknowledges each deletion. Killed at a
  // random point -- maybe between a commit and its unlink, or between a put's rename and its row --
  // the reopened store must hold no asset file without a row and no row without its file.
  TempDir dir;
  const std::string shared = assetBytes(1'000'000);
  const std::string shared_id = sha256Hex(shared);
  {
    auto store = openSqliteStore(dir.str());
    ASSERT_TRUE(store) << store.status().toString();
    ASSERT_TRUE((*store)->putAsset(shared, "application/octet-stream"));
    ASSERT_TRUE((*store)->createSession("keeper", "{}"));
    ASSERT_TRUE((*store)->addAssetRefs("keeper", {shared_id}));
  }
  std::random_device rd;
  const unsigned seed = rd();
  SCOPED_TRACE(cat({"seed ", std::to_string(seed)}));
  std::mt19937 rng(seed);
  const std::size_t n = std::uniform_int_distribution<std::size_t>(5, 30)(rng);
  const std::vector<std::uint64_t> acked = runAndKill(n, [&](int out) {
    auto store = openSqliteStore(dir.str());
    if (!store) return 2;
    for (std::uint64_t i = 0;; ++i) {
      const std::string session = cat({"s", std::to_string(i)});
      if (!(*store)->createSession(session, "{}")) return 3;
      Expected<std::string> id = (*store)->putAsset(assetBytes(i), "application/octet-stream");
      if (!id) return 4;
      if (!(*store)->addAssetRefs(session, {*id, shared_id})) return 5;
      if (!(*store)->deleteSession(session)) return 6;
      if (!writeAll(out, &i, sizeof(i))) return 7;
    }
  });
  ASSERT_GE(acked.size(), n);

  auto store = openSqliteStore(dir.str());
  ASSERT_TRUE(store) << store.status().toString();
  // Acknowledged deletions took their asset with them, and it did not come back.
  for (std::uint64_t i : acked) {
    const std::string id = sha256Hex(assetBytes(i));
    EXPECT_EQ((*store)->getAsset(id).status().code(), StatusCode::kNotFound) << i;
    EXPECT_FALSE(fs::exists(dir.path() / "assets" / id)) << i;
  }
  // The shared asset stayed with its other session.
  Expected<Asset> a = (*store)->getAsset(shared_id);
  ASSERT_TRUE(a) << a.status().toString();
  EXPECT_TRUE(a->bytes == shared);
  // Every file left is a complete asset with its row (hasAsset checks both); no temp files.
  std::size_t files = 0;
  for (const auto& e : fs::directory_iterator(dir.path() / "assets")) {
    const std::string name = e.path().filename().string();
    EXPECT_TRUE(isSha256Hex(name)) << name;
    EXPECT_TRUE((*store)->hasAsset(name)) << "a file without its row: " << name;
    ++files;
  }
  // At most the session in flight at the kill still holds its asset.
  EXPECT_LE(files, 2u);
  Expected<std::vector<SessionSummary>> sessions = (*store)->listSessions();
  ASSERT_TRUE(sessions) << sessions.status().toString();
  EXPECT_LE(sessions->size(), 2u);
}


// Bounded journals (issue 16): the child appends, and every few revisions stores a large snapshot
// and compacts the journal it covers, so that most of its time is spent inside those two
// transactions; the parent kills it at a random point. Nothing acknowledged is lost: the snapshot
// and the journal left together reach at least the last acknowledged revision, the journal is a
// gap-free suffix that starts no later than just after the snapshot, and the snapshot is whole.
std::string snapshotFor(std::uint64_t revision) {
  std::string s = cat({"snapshot@", std::to_string(revision), ":"});
  s.append(256 * 1024, static_cast<char>('a' + revision % 26));
  return s;
}

TEST(SqliteStoreCrash, SnapshotsAndCompactionLoseNoAcknowledgedAppendUnderKill9) {
  TempDir dir;
  {
    auto store = openSqliteStore(dir.str());
    ASSERT_TRUE(store) << store.status().toString();
    ASSERT_TRUE((*store)->createSession("s", "{}"));
  }
  std::random_device rd;
  const unsigned seed = rd();
  SCOPED_TRACE(cat({"seed ", std::to_string(seed)}));
  std::mt19937 rng(seed);
  std::uniform_int_distribution<std::size_t> kill_after(10, 120);
  constexpr std::uint64_t kEvery = 3;  // a snapshot and a compaction after every third append

  std::uint64_t start = 0;
  for (int round = 0; round < 4; ++round) {
    const std::size_t n = kill_after(rng);
    SCOPED_TRACE(cat({"round ", std::to_string(round)}) + cat({", kill after ", std::to_string(n)}));
    const std::vector<std::uint64_t> acked = runAndKill(n, [&](int out) {
      auto store = openSqliteStore(dir.str());
      if (!store) return 2;
      for (std::uint64_t r = start;; ++r) {
        Expected<std::uint64_t> rev = (*store)->append("s", r, editFor(r + 1));
        if (!rev || *rev != r + 1) return 3;
        if (!writeAll(out, &*rev, sizeof(*rev))) return 4;  // acknowledged only now
        if (*rev % kEvery != 0) continue;
        if (!(*store)->putSnapshot("s", *rev, snapshotFor(*rev))) return 5;
        if (!(*store)->compactJournal("s", *rev)) return 6;
      }
    });
    ASSERT_GE(acked.size(), n);
    for (std::size_t i = 0; i < acked.size(); ++i) ASSERT_EQ(acked[i], start + i + 1);

    auto store = openSqliteStore(dir.str());
    ASSERT_TRUE(store) << store.status().toString();
    Expected<SessionRecord> rec = (*store)->loadSession("s");
    ASSERT_TRUE(rec) << rec.status().toString();
    ASSERT_GE(rec->last_revision, acked.back());
    EXPECT_LE(rec->last_revision, acked.back() + 1);
    const std::uint64_t snap = rec->snapshot ? rec->snapshot->revision : 0;
    if (rec->snapshot) {
      EXPECT_EQ(rec->snapshot->state_json, snapshotFor(snap)) << "a torn or foreign snapshot";
      EXPECT_EQ(snap % kEvery, 0u);
      EXPECT_LE(snap, rec->last_revision);
    }
    // The journal: snap + 1 .. last_revision at least (entries the snapshot covers may remain, when
    // the kill came between the snapshot and its compaction), without gaps.
    const std::uint64_t first = rec->journal.empty() ? rec->last_revision + 1 : rec->journal.front().revision;
    ASSERT_LE(first, snap + 1) << "entries neither in the snapshot nor in the journal";
    ASSERT_EQ(rec->journal.size(), rec->last_revision + 1 - first);
    for (std::size_t i = 0; i < rec->journal.size(); ++i) {
      ASSERT_EQ(rec->journal[i].revision, first + i);
      ASSERT_EQ(rec->journal[i].edit_json, editFor(first + i));
    }
    // Compaction ran whenever it could: at most the entries of the last interval are covered twice.
    EXPECT_GE(first + kEvery, snap + 1);
    start = rec->last_revision;
  }
}

}  // namespace
}  // namespace flexi::server
