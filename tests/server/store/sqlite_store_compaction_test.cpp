// Journal compaction on SQLite: a store that snapshots and compacts stays about the size of one
// holding just the snapshot, however many edits went through it. (What compaction deletes and
// keeps, across reopening and deletion, is in the contract tests for both backends:
// session_store_contract_test.cpp.)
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

void appendN(SessionStore& store, const std::string& id, std::uint64_t from, std::uint64_t n) {
  for (std::uint64_t r = from; r < from + n; ++r) {
    auto rev = store.append(id, r, editFor(r + 1));
    ASSERT_TRUE(rev) << rev.status().toString();
    ASSERT_EQ(*rev, r + 1);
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
  // A history snapshot's size: what 1000 undo steps of drags cost (toSnapshotJson, session_state_json.h).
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
