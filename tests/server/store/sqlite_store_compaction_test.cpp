// Journal compaction (SessionStore::compactJournal): only what a stored snapshot covers goes, the
// journal stays a gap-free suffix ending at last_revision, appends go on where they were, and a
// store that snapshots and compacts stays the size of one holding just the snapshot, however many
// edits went through it.
#include <gtest/gtest.h>

#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <string>

#include "server/store/sqlite_store.h"
#include "tests/server/store/store_test_util.h"

namespace flexi::server {
namespace {

namespace fs = std::filesystem;
using testing::cat;
using testing::TempDir;

std::string editFor(std::uint64_t revision) {
  return cat({R"({"op":"move_constraint","sticker":"s1","constraint":"c2","image":[)", std::to_string(revision),
              R"(.25,417.5],"drag":"g)", std::to_string(revision / 50), R"("})"});
}

std::unique_ptr<SessionStore> open(const TempDir& dir) {
  auto store = openSqliteStore(dir.str());
  EXPECT_TRUE(store) << store.status().toString();
  return store ? std::move(store).value() : nullptr;
}

void appendN(SessionStore& store, const std::string& id, std::uint64_t from, std::uint64_t n) {
  for (std::uint64_t r = from; r < from + n; ++r) {
    auto rev = store.append(id, r, editFor(r + 1));
    ASSERT_TRUE(rev) << rev.status().toString();
    ASSERT_EQ(*rev, r + 1);
  }
}

TEST(SqliteStoreCompaction, DeletesOnlyWhatTheSnapshotCovers) {
  TempDir dir;
  auto store = open(dir);
  ASSERT_TRUE(store);
  ASSERT_TRUE(store->createSession("s", "{}"));
  ASSERT_NO_FATAL_FAILURE(appendN(*store, "s", 0, 10));

  // No snapshot: nothing may go (0 is a no-op, allowed).
  auto none = store->compactJournal("s", 3);
  ASSERT_FALSE(none);
  EXPECT_EQ(none.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_NE(none.status().message().find("no snapshot"), std::string::npos) << none.status().message();
  ASSERT_TRUE(store->compactJournal("s", 0));
  EXPECT_EQ(*store->compactJournal("s", 0), 0u);
  EXPECT_EQ(store->loadSession("s")->journal.size(), 10u);

  ASSERT_TRUE(store->putSnapshot("s", 6, "state@6"));
  // Past the snapshot: refused, nothing deleted.
  auto past = store->compactJournal("s", 7);
  ASSERT_FALSE(past);
  EXPECT_EQ(past.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_NE(past.status().message().find("up to 6"), std::string::npos) << past.status().message();
  EXPECT_EQ(store->loadSession("s")->journal.size(), 10u);

  auto n = store->compactJournal("s", 4);
  ASSERT_TRUE(n) << n.status().toString();
  EXPECT_EQ(*n, 4u);
  n = store->compactJournal("s", 6);
  ASSERT_TRUE(n) << n.status().toString();
  EXPECT_EQ(*n, 2u);
  EXPECT_EQ(*store->compactJournal("s", 6), 0u);  // idempotent
  EXPECT_EQ(*store->compactJournal("s", 2), 0u);

  auto rec = store->loadSession("s");
  ASSERT_TRUE(rec) << rec.status().toString();
  EXPECT_EQ(rec->last_revision, 10u);
  ASSERT_TRUE(rec->snapshot);
  EXPECT_EQ(rec->snapshot->revision, 6u);
  EXPECT_EQ(rec->snapshot->state_json, "state@6");
  ASSERT_EQ(rec->journal.size(), 4u);
  for (std::size_t i = 0; i < rec->journal.size(); ++i) {
    EXPECT_EQ(rec->journal[i].revision, 7 + i);
    EXPECT_EQ(rec->journal[i].edit_json, editFor(7 + i));
  }
  // Appends go on from last_revision: the compare-and-set is on it, not on the stored entries.
  EXPECT_EQ(store->append("s", 6, "late").status().code(), StatusCode::kFailedPrecondition);
  ASSERT_NO_FATAL_FAILURE(appendN(*store, "s", 10, 2));
  // A snapshot at the last revision covers everything: the journal may become empty.
  ASSERT_TRUE(store->putSnapshot("s", 12, "state@12"));
  EXPECT_EQ(*store->compactJournal("s", 12), 6u);
  rec = store->loadSession("s");
  EXPECT_TRUE(rec->journal.empty());
  EXPECT_EQ(rec->last_revision, 12u);
  EXPECT_EQ(rec->snapshot->revision, 12u);
  // An older snapshot than the stored one is still refused; the journal goes on.
  EXPECT_EQ(store->putSnapshot("s", 10, "old").code(), StatusCode::kFailedPrecondition);
  ASSERT_NO_FATAL_FAILURE(appendN(*store, "s", 12, 1));
  EXPECT_EQ(store->loadSession("s")->journal.at(0).revision, 13u);

  // Errors.
  EXPECT_EQ(store->compactJournal("nope", 1).status().code(), StatusCode::kNotFound);
  EXPECT_EQ(store->compactJournal("", 1).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(store->compactJournal("s", UINT64_MAX).status().code(), StatusCode::kInvalidArgument);
  // Other sessions are untouched.
  ASSERT_TRUE(store->createSession("t", "{}"));
  ASSERT_NO_FATAL_FAILURE(appendN(*store, "t", 0, 3));
  ASSERT_TRUE(store->putSnapshot("s", 13, "state@13"));
  EXPECT_EQ(*store->compactJournal("s", 13), 1u);
  EXPECT_EQ(store->loadSession("t")->journal.size(), 3u);
}

TEST(SqliteStoreCompaction, CompactedJournalSurvivesReopenAndDelete) {
  TempDir dir;
  {
    auto store = open(dir);
    ASSERT_TRUE(store);
    ASSERT_TRUE(store->createSession("s", "{}"));
    ASSERT_NO_FATAL_FAILURE(appendN(*store, "s", 0, 20));
    ASSERT_TRUE(store->putSnapshot("s", 15, "state@15"));
    ASSERT_EQ(*store->compactJournal("s", 15), 15u);
  }
  {
    auto store = open(dir);
    ASSERT_TRUE(store);
    auto rec = store->loadSession("s");
    ASSERT_TRUE(rec) << rec.status().toString();
    EXPECT_EQ(rec->last_revision, 20u);
    ASSERT_EQ(rec->journal.size(), 5u);
    EXPECT_EQ(rec->journal.front().revision, 16u);
    EXPECT_EQ(rec->snapshot->state_json, "state@15");
    auto list = store->listSessions();
    ASSERT_TRUE(list);
    ASSERT_EQ(list->size(), 1u);
    EXPECT_EQ((*list)[0].last_revision, 20u);
    ASSERT_TRUE(store->deleteSession("s"));
    EXPECT_EQ(store->compactJournal("s", 1).status().code(), StatusCode::kNotFound);
  }
}

// A temp directory on /dev/shm when there is one: the size test makes thousands of appends, each
// an fsync on a disk (milliseconds), none on tmpfs; sizes do not depend on it.
class ScratchDir {
 public:
  explicit ScratchDir(const std::string& tag) {
    std::error_code ec;
    const fs::path base = fs::is_directory("/dev/shm", ec) ? fs::path("/dev/shm") : fs::temp_directory_path();
    path_ = base / cat({"flexi_compaction_", tag, "_", std::to_string(::getpid())});
    fs::remove_all(path_, ec);
  }
  ~ScratchDir() {
    std::error_code ec;
    fs::remove_all(path_, ec);
  }
  const fs::path& path() const { return path_; }
  std::string str() const { return path_.string(); }

 private:
  fs::path path_;
};

std::unique_ptr<SessionStore> open(const ScratchDir& dir) {
  auto store = openSqliteStore(dir.str());
  EXPECT_TRUE(store) << store.status().toString();
  return store ? std::move(store).value() : nullptr;
}

std::uintmax_t databaseBytes(const ScratchDir& dir) {
  // At rest: the store is closed, so the WAL was checkpointed into the database and removed.
  std::error_code ec;
  const fs::path db = dir.path() / kSqliteDatabaseFileName;
  std::uintmax_t bytes = fs::file_size(db, ec);
  const std::uintmax_t wal = fs::file_size(fs::path(db.string() + "-wal"), ec);
  if (!ec) bytes += wal;
  return bytes;
}

// Issue 16's size target at a test-sized N (the benchmark measures 100K edits): a session that
// took kEdits drag steps with a snapshot and a compaction every kEvery revisions takes at most
// twice the space of a fresh session holding the same snapshot and no journal.
TEST(SqliteStoreCompaction, StoreSizeStaysWithinTwiceAFreshSessionWithTheSameState) {
  constexpr std::uint64_t kEdits = 10000, kEvery = 1000;
  // A history snapshot's size: what 1000 undo steps of drags cost (EditHistory::toSnapshotJson).
  const std::string snapshot(300 * 1024, 's');
  ScratchDir busy("busy"), fresh("fresh"), unbounded("unbounded");
  {
    auto store = open(busy);
    ASSERT_TRUE(store);
    ASSERT_TRUE(store->createSession("s", "{}"));
    for (std::uint64_t r = 0; r < kEdits; r += kEvery) {
      ASSERT_NO_FATAL_FAILURE(appendN(*store, "s", r, kEvery));
      ASSERT_TRUE(store->putSnapshot("s", r + kEvery, snapshot));
      ASSERT_TRUE(store->compactJournal("s", r + kEvery));
    }
  }
  {
    auto store = open(fresh);
    ASSERT_TRUE(store);
    ASSERT_TRUE(store->createSession("s", "{}"));
    ASSERT_NO_FATAL_FAILURE(appendN(*store, "s", 0, 1));
    ASSERT_TRUE(store->putSnapshot("s", 1, snapshot));
    ASSERT_TRUE(store->compactJournal("s", 1));
  }
  {
    auto store = open(unbounded);
    ASSERT_TRUE(store);
    ASSERT_TRUE(store->createSession("s", "{}"));
    ASSERT_NO_FATAL_FAILURE(appendN(*store, "s", 0, kEdits));
    ASSERT_TRUE(store->putSnapshot("s", kEdits, snapshot));  // a snapshot, but no compaction
  }
  const double busy_bytes = static_cast<double>(databaseBytes(busy));
  const double fresh_bytes = static_cast<double>(databaseBytes(fresh));
  const double unbounded_bytes = static_cast<double>(databaseBytes(unbounded));
  RecordProperty("busy_bytes", std::to_string(busy_bytes));
  RecordProperty("fresh_bytes", std::to_string(fresh_bytes));
  std::printf("store at rest: %.0f bytes after %llu edits with compaction, %.0f fresh, %.0f without compaction\n",
              busy_bytes, static_cast<unsigned long long>(kEdits), fresh_bytes, unbounded_bytes);
  EXPECT_LE(busy_bytes, 2.0 * fresh_bytes) << "busy " << busy_bytes << " B, fresh " << fresh_bytes << " B";
  // The control: without compaction the journal is what the store is made of.
  EXPECT_GT(unbounded_bytes, busy_bytes + 0.5 * static_cast<double>(kEdits * editFor(kEdits).size()))
      << "unbounded " << unbounded_bytes << " B, busy " << busy_bytes << " B";
}

}  // namespace
}  // namespace flexi::server
