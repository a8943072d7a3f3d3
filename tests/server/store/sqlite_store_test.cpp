// What only the SQLite store has: its database file and schema versions, asset files beside it,
// the orphan sweep at open. The SessionStore contract itself, which it shares with the PostgreSQL
// store, is tested once per backend in session_store_contract_test.cpp.
#include "server/store/sqlite_store.h"

#include <gtest/gtest.h>
#include <sqlite3.h>

#include <filesystem>
#include <fstream>
#include <random>
#include <string>
#include <vector>

#include "server/store/sha256.h"
#include "tests/server/store/store_test_util.h"

namespace flexi::server {
namespace {

namespace fs = std::filesystem;
using testing::cat;
using testing::TempDir;

std::unique_ptr<SessionStore> openOrDie(const TempDir& dir, const SqliteStoreOptions& options = {}) {
  Expected<std::unique_ptr<SessionStore>> store = openSqliteStore(dir.str(), options);
  if (!store) ADD_FAILURE() << store.status().toString();
  return store ? std::move(store).value() : nullptr;
}

std::vector<fs::path> filesIn(const fs::path& dir) {
  std::vector<fs::path> out;
  for (const auto& e : fs::directory_iterator(dir)) out.push_back(e.path());
  return out;
}

std::string randomBytes(std::size_t n, unsigned seed) {
  std::mt19937 rng(seed);
  std::string s(n, '\0');
  for (char& c : s) c = static_cast<char>(rng() & 0xff);
  return s;
}

/// Runs SQL on the store's database file directly (to forge what another build would write).
void rawSql(const TempDir& dir, const char* sql) {
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open((dir.path() / kSqliteDatabaseFileName).c_str(), &db), SQLITE_OK);
  char* err = nullptr;
  const int rc = sqlite3_exec(db, sql, nullptr, nullptr, &err);
  EXPECT_EQ(rc, SQLITE_OK) << (err ? err : "");
  sqlite3_free(err);
  sqlite3_close(db);
}

bool assetFileExists(const TempDir& dir, const std::string& id) { return fs::exists(dir.path() / "assets" / id); }

/// Stored completely (row, file, bytes) or not at all (no row, no file); anything else fails.
void expectAssetState(SessionStore& store, const TempDir& dir, const std::string& bytes, bool stored) {
  const std::string id = sha256Hex(bytes);
  EXPECT_EQ(testing::sqliteAssetRowExists(dir.path(), id), stored) << id;
  EXPECT_EQ(assetFileExists(dir, id), stored) << id;
  EXPECT_EQ(store.hasAsset(id), stored) << id;
  Expected<Asset> a = store.getAsset(id);
  if (stored) {
    ASSERT_TRUE(a) << a.status().toString();
    EXPECT_TRUE(a->bytes == bytes) << id;
  } else {
    EXPECT_EQ(a.status().code(), StatusCode::kNotFound) << a.status().toString();
  }
}

// ---- Opening ----------------------------------------------------------------------------------------

TEST(SqliteStore, OpenCreatesDirectoryAndDatabase) {
  TempDir dir;
  const fs::path data = dir.path() / "nested" / "data";
  {
    Expected<std::unique_ptr<SessionStore>> store = openSqliteStore(data.string());
    ASSERT_TRUE(store) << store.status().toString();
    EXPECT_TRUE(fs::is_regular_file(data / kSqliteDatabaseFileName));
    EXPECT_TRUE(fs::is_directory(data / "assets"));
    Expected<std::vector<SessionSummary>> list = (*store)->listSessions();
    ASSERT_TRUE(list) << list.status().toString();
    EXPECT_TRUE(list->empty());
  }
  // Written with our schema version and application id, in WAL mode.
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open((data / kSqliteDatabaseFileName).c_str(), &db), SQLITE_OK);
  auto queryInt = [&](const char* sql) {
    sqlite3_stmt* st = nullptr;
    EXPECT_EQ(sqlite3_prepare_v2(db, sql, -1, &st, nullptr), SQLITE_OK);
    EXPECT_EQ(sqlite3_step(st), SQLITE_ROW);
    const std::int64_t v = sqlite3_column_int64(st, 0);
    sqlite3_finalize(st);
    return v;
  };
  EXPECT_EQ(queryInt("PRAGMA user_version"), kSqliteSchemaVersion);
  EXPECT_EQ(queryInt("PRAGMA application_id"), kSqliteApplicationId);
  sqlite3_stmt* st = nullptr;
  ASSERT_EQ(sqlite3_prepare_v2(db, "PRAGMA journal_mode", -1, &st, nullptr), SQLITE_OK);
  ASSERT_EQ(sqlite3_step(st), SQLITE_ROW);
  EXPECT_STREQ(reinterpret_cast<const char*>(sqlite3_column_text(st, 0)), "wal");
  sqlite3_finalize(st);
  sqlite3_close(db);
}

TEST(SqliteStore, BadOptionsRefused) {
  TempDir dir;
  SqliteStoreOptions o;
  o.reader_connections = 0;
  EXPECT_EQ(openSqliteStore(dir.str(), o).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(openSqliteStore("").status().code(), StatusCode::kInvalidArgument);
}

TEST(SqliteStore, DataDirThatIsAFileIsAnError) {
  TempDir dir;
  const fs::path file = dir.path() / "not_a_dir";
  std::ofstream(file) << "x";
  Expected<std::unique_ptr<SessionStore>> store = openSqliteStore(file.string());
  ASSERT_FALSE(store);
  EXPECT_EQ(store.status().code(), StatusCode::kIoError) << store.status().toString();
}

TEST(SqliteStore, CorruptDatabaseFileIsAnErrorStatus) {
  for (std::size_t size : {std::size_t{100}, std::size_t{4096}, std::size_t{65536}}) {
    TempDir dir;
    std::ofstream(dir.path() / kSqliteDatabaseFileName, std::ios::binary) << randomBytes(size, 42 + size);
    Expected<std::unique_ptr<SessionStore>> store = openSqliteStore(dir.str());
    ASSERT_FALSE(store) << size;
    EXPECT_EQ(store.status().code(), StatusCode::kParseError) << store.status().toString();
    EXPECT_NE(store.status().message().find("not a database"), std::string::npos) << store.status().toString();
    EXPECT_NE(store.status().message().find(kSqliteDatabaseFileName), std::string::npos) << store.status().toString();
  }
}

TEST(SqliteStore, DamagedPagesGiveErrorsNotCrashes) {
  // A valid header with garbage after it: opening or the first reads fail with a Status.
  TempDir dir;
  {
    auto store = openOrDie(dir);
    ASSERT_TRUE(store);
    ASSERT_TRUE(store->createSession("s", "{}"));
    for (int i = 0; i < 50; ++i) ASSERT_TRUE(store->append("s", i, std::string(2000, 'e')));
  }
  const fs::path db = dir.path() / kSqliteDatabaseFileName;
  const auto size = fs::file_size(db);
  ASSERT_GT(size, 8192u);
  {
    std::fstream f(db, std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(4096);  // page 2 onwards (page size 4096), header page intact
    const std::string junk = randomBytes(size - 4096, 7);
    f.write(junk.data(), static_cast<std::streamsize>(junk.size()));
  }
  Expected<std::unique_ptr<SessionStore>> store = openSqliteStore(dir.str());
  if (!store) {  // the open's own first read may already hit a damaged page
    EXPECT_EQ(store.status().code(), StatusCode::kParseError) << store.status().toString();
    return;
  }
  Expected<SessionRecord> rec = (*store)->loadSession("s");
  EXPECT_FALSE(rec);
  EXPECT_EQ(rec.status().code(), StatusCode::kParseError) << rec.status().toString();
}

TEST(SqliteStore, NewerSchemaVersionIsRefused) {
  TempDir dir;
  { ASSERT_TRUE(openOrDie(dir)); }
  rawSql(dir, "PRAGMA user_version = 99");
  Expected<std::unique_ptr<SessionStore>> store = openSqliteStore(dir.str());
  ASSERT_FALSE(store);
  EXPECT_EQ(store.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_NE(store.status().message().find("schema version 99"), std::string::npos) << store.status().toString();
  EXPECT_NE(store.status().message().find("newer"), std::string::npos) << store.status().toString();
}

TEST(SqliteStore, ForeignSqliteDatabaseIsRefusedAndUntouched) {
  TempDir dir;
  rawSql(dir, "CREATE TABLE other(x INTEGER); INSERT INTO other VALUES(1);");
  Expected<std::unique_ptr<SessionStore>> store = openSqliteStore(dir.str());
  ASSERT_FALSE(store);
  EXPECT_EQ(store.status().code(), StatusCode::kFailedPrecondition) << store.status().toString();

  TempDir dir2;
  rawSql(dir2, "PRAGMA application_id = 1234");
  store = openSqliteStore(dir2.str());
  ASSERT_FALSE(store);
  EXPECT_NE(store.status().message().find("another application"), std::string::npos) << store.status().toString();
}

// ---- Assets -----------------------------------------------------------------------------------------

TEST(SqliteStore, SameBytesStoredOnce) {
  TempDir dir;
  auto store = openOrDie(dir);
  ASSERT_TRUE(store);
  const std::string bytes = randomBytes(100'000, 2);
  Expected<std::string> a = store->putAsset(bytes, "image/png");
  ASSERT_TRUE(a) << a.status().toString();
  const fs::path file = dir.path() / "assets" / *a;
  const auto first_write = fs::last_write_time(file);
  Expected<std::string> b = store->putAsset(bytes, "image/jpeg");  // same bytes: no-op, first type stays
  ASSERT_TRUE(b) << b.status().toString();
  EXPECT_EQ(*a, *b);
  EXPECT_EQ(filesIn(dir.path() / "assets").size(), 1u);
  EXPECT_EQ(fs::last_write_time(file), first_write);
  EXPECT_EQ(store->getAsset(*a)->media_type, "image/png");
  // Other bytes: a second file.
  ASSERT_TRUE(store->putAsset(bytes + "!", "image/png"));
  EXPECT_EQ(filesIn(dir.path() / "assets").size(), 2u);
}

TEST(SqliteStore, AssetLimitAndDamageDetected) {
  TempDir dir;
  SqliteStoreOptions o;
  o.max_asset_bytes = 1000;
  o.verify_assets_on_read = true;
  auto store = openOrDie(dir, o);
  ASSERT_TRUE(store);
  EXPECT_EQ(store->putAsset(std::string(1001, 'x'), "a/b").status().code(), StatusCode::kResourceExhausted);
  EXPECT_TRUE(filesIn(dir.path() / "assets").empty());
  Expected<std::string> id = store->putAsset(std::string(1000, 'x'), "a/b");
  ASSERT_TRUE(id) << id.status().toString();
  const fs::path file = dir.path() / "assets" / *id;
  // Same size, other bytes: only the hash check sees it.
  std::ofstream(file, std::ios::binary | std::ios::trunc) << std::string(1000, 'y');
  EXPECT_EQ(store->getAsset(*id).status().code(), StatusCode::kParseError);
  // Truncated: the size check sees it.
  std::ofstream(file, std::ios::binary | std::ios::trunc) << "short";
  EXPECT_EQ(store->getAsset(*id).status().code(), StatusCode::kParseError);
  EXPECT_FALSE(store->hasAsset(*id));
  // Putting the bytes again repairs the file.
  ASSERT_TRUE(store->putAsset(std::string(1000, 'x'), "a/b"));
  Expected<Asset> again = store->getAsset(*id);
  ASSERT_TRUE(again) << again.status().toString();
  EXPECT_EQ(again->bytes, std::string(1000, 'x'));
  // Deleted: an error, not a crash.
  fs::remove(file);
  EXPECT_FALSE(store->getAsset(*id));
  EXPECT_FALSE(store->hasAsset(*id));
}

// ---- Migrations and the orphan sweep -----------------------------------------------------------------

TEST(SqliteStore, MigrationFromVersion1PinsTheExistingAssets) {
  TempDir dir;
  // A database as version 1 wrote it: its tables as kMigrations[0] creates them, one session, two
  // assets (one shared later by a new session, one only by the old session as far as anyone knows).
  const std::string legacy_shared = randomBytes(20'000, 30), legacy_only = randomBytes(20'000, 31);
  const std::string shared_id = sha256Hex(legacy_shared), only_id = sha256Hex(legacy_only);
  fs::create_directories(dir.path() / "assets");
  std::ofstream(dir.path() / "assets" / shared_id, std::ios::binary) << legacy_shared;
  std::ofstream(dir.path() / "assets" / only_id, std::ios::binary) << legacy_only;
  rawSql(dir, R"sql(
PRAGMA application_id = 1179408467;
PRAGMA user_version = 1;
CREATE TABLE assets(
  id TEXT PRIMARY KEY NOT NULL, media_type TEXT NOT NULL, size INTEGER NOT NULL, created_ms INTEGER NOT NULL
) STRICT, WITHOUT ROWID;
CREATE TABLE sessions(
  id TEXT PRIMARY KEY NOT NULL, meta_json TEXT NOT NULL, created_ms INTEGER NOT NULL,
  last_activity_ms INTEGER NOT NULL, last_revision INTEGER NOT NULL DEFAULT 0
) STRICT;
CREATE TABLE journal(
  session_id TEXT NOT NULL REFERENCES sessions(id) ON DELETE CASCADE, revision INTEGER NOT NULL,
  edit_json TEXT NOT NULL, unix_ms INTEGER NOT NULL, PRIMARY KEY(session_id, revision)
) STRICT;
CREATE TABLE snapshots(
  session_id TEXT PRIMARY KEY NOT NULL REFERENCES sessions(id) ON DELETE CASCADE, revision INTEGER NOT NULL,
  state_json TEXT NOT NULL, unix_ms INTEGER NOT NULL
) STRICT;
INSERT INTO sessions VALUES('old', '{"mesh":"legacy"}', 1, 2, 1);
INSERT INTO journal VALUES('old', 1, 'edit1', 2);
)sql");
  static_assert(kSqliteApplicationId == 1179408467);
  rawSql(dir, cat({"INSERT INTO assets VALUES('", shared_id, "', 'model/gltf-binary', 20000, 1)"}).c_str());
  rawSql(dir, cat({"INSERT INTO assets VALUES('", only_id, "', 'image/png', 20000, 1)"}).c_str());

  auto store = openOrDie(dir);
  ASSERT_TRUE(store);
  // The old data reads as before, the old session has no references.
  Expected<SessionRecord> old = store->loadSession("old");
  ASSERT_TRUE(old) << old.status().toString();
  ASSERT_EQ(old->journal.size(), 1u);
  EXPECT_EQ(old->journal[0].edit_json, "edit1");
  EXPECT_TRUE(store->assetRefs("old")->empty());
  expectAssetState(*store, dir, legacy_shared, true);
  EXPECT_EQ(store->getAsset(shared_id)->media_type, "model/gltf-binary");

  // A new session uses a legacy asset and a new one; deleting it collects only the new one.
  const std::string fresh = randomBytes(20'000, 32);
  Expected<std::string> fresh_id = store->putAsset(fresh, "a/b");
  ASSERT_TRUE(fresh_id);
  ASSERT_TRUE(store->createSession("new", "{}"));
  ASSERT_TRUE(store->addAssetRefs("new", {shared_id, *fresh_id}));
  ASSERT_TRUE(store->deleteSession("new"));
  expectAssetState(*store, dir, legacy_shared, true);  // the old session may still need it
  expectAssetState(*store, dir, fresh, false);
  // Pinned for good: even a session that references the legacy asset explicitly, and the old session
  // itself, do not take it with them.
  ASSERT_TRUE(store->addAssetRefs("old", {only_id}));
  ASSERT_TRUE(store->deleteSession("old"));
  expectAssetState(*store, dir, legacy_shared, true);
  expectAssetState(*store, dir, legacy_only, true);

  store.reset();
  store = openOrDie(dir);  // migrated once: reopening neither re-migrates nor sweeps them
  ASSERT_TRUE(store);
  expectAssetState(*store, dir, legacy_shared, true);
  expectAssetState(*store, dir, legacy_only, true);
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open((dir.path() / kSqliteDatabaseFileName).c_str(), &db), SQLITE_OK);
  sqlite3_stmt* st = nullptr;
  ASSERT_EQ(sqlite3_prepare_v2(db, "PRAGMA user_version", -1, &st, nullptr), SQLITE_OK);
  ASSERT_EQ(sqlite3_step(st), SQLITE_ROW);
  EXPECT_EQ(sqlite3_column_int(st, 0), kSqliteSchemaVersion);  // migrated through every version since 1
  sqlite3_finalize(st);
  sqlite3_close(db);
}

TEST(SqliteStore, AssetFilesWithoutRowAreRemovedAtOpen) {
  TempDir dir;
  const std::string kept = randomBytes(10'000, 40), collected = randomBytes(10'000, 41);
  {
    auto store = openOrDie(dir);
    ASSERT_TRUE(store);
    ASSERT_TRUE(store->putAsset(kept, "a/b"));
    ASSERT_TRUE(store->putAsset(collected, "a/b"));
  }
  // A crash after deleteSession's commit and before its unlink: the row is gone, the file is not.
  rawSql(dir, cat({"DELETE FROM assets WHERE id = '", sha256Hex(collected), "'"}).c_str());
  // A crash between putAsset's rename and its row: a complete file nobody recorded.
  const std::string unrecorded = randomBytes(10'000, 42);
  std::ofstream(dir.path() / "assets" / sha256Hex(unrecorded), std::ios::binary) << unrecorded;
  // Not named like an asset: not ours to judge, left alone.
  std::ofstream(dir.path() / "assets" / "README") << "x";
  ASSERT_EQ(filesIn(dir.path() / "assets").size(), 4u);

  auto store = openOrDie(dir);
  ASSERT_TRUE(store);
  expectAssetState(*store, dir, kept, true);
  expectAssetState(*store, dir, collected, false);
  expectAssetState(*store, dir, unrecorded, false);
  EXPECT_TRUE(fs::exists(dir.path() / "assets" / "README"));
  EXPECT_EQ(filesIn(dir.path() / "assets").size(), 2u);
  // The removed bytes can be stored again.
  ASSERT_TRUE(store->putAsset(collected, "a/b"));
  expectAssetState(*store, dir, collected, true);
}

}  // namespace
}  // namespace flexi::server
