#include "server/store/sqlite_store.h"

#include <gtest/gtest.h>
#include <sqlite3.h>

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <random>
#include <string>
#include <thread>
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

std::int64_t nowMs() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(std::chrono::system_clock::now().time_since_epoch())
      .count();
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

/// True when the store's database has a row for asset `id` (read directly, beside the store).
bool assetRowExists(const TempDir& dir, const std::string& id) {
  sqlite3* db = nullptr;
  EXPECT_EQ(sqlite3_open_v2((dir.path() / kSqliteDatabaseFileName).c_str(), &db, SQLITE_OPEN_READONLY, nullptr),
            SQLITE_OK);
  sqlite3_stmt* st = nullptr;
  EXPECT_EQ(sqlite3_prepare_v2(db, "SELECT 1 FROM assets WHERE id = ?1", -1, &st, nullptr), SQLITE_OK);
  sqlite3_bind_text(st, 1, id.c_str(), -1, SQLITE_TRANSIENT);
  const int rc = sqlite3_step(st);
  EXPECT_TRUE(rc == SQLITE_ROW || rc == SQLITE_DONE) << sqlite3_errmsg(db);
  sqlite3_finalize(st);
  sqlite3_close(db);
  return rc == SQLITE_ROW;
}

bool assetFileExists(const TempDir& dir, const std::string& id) { return fs::exists(dir.path() / "assets" / id); }

/// Stored completely (row, file, bytes) or not at all (no row, no file); anything else fails.
void expectAssetState(SessionStore& store, const TempDir& dir, const std::string& bytes, bool stored) {
  const std::string id = sha256Hex(bytes);
  EXPECT_EQ(assetRowExists(dir, id), stored) << id;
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

TEST(SqliteStore, AssetRoundTripAndKnownIds) {
  TempDir dir;
  auto store = openOrDie(dir);
  ASSERT_TRUE(store);
  Expected<std::string> empty = store->putAsset("", "application/octet-stream");
  ASSERT_TRUE(empty) << empty.status().toString();
  EXPECT_EQ(*empty, "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
  Expected<std::string> abc = store->putAsset("abc", "text/plain");
  ASSERT_TRUE(abc) << abc.status().toString();
  EXPECT_EQ(*abc, "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");

  const std::string mesh = randomBytes(3'000'000, 1);  // binary with NULs, several MB
  Expected<std::string> id = store->putAsset(mesh, "model/gltf-binary");
  ASSERT_TRUE(id) << id.status().toString();
  EXPECT_EQ(*id, sha256Hex(mesh));
  EXPECT_TRUE(store->hasAsset(*id));

  Expected<Asset> got = store->getAsset(*id);
  ASSERT_TRUE(got) << got.status().toString();
  EXPECT_EQ(got->id, *id);
  EXPECT_EQ(got->media_type, "model/gltf-binary");
  EXPECT_TRUE(got->bytes == mesh);
  Expected<Asset> got_empty = store->getAsset(*empty);
  ASSERT_TRUE(got_empty);
  EXPECT_TRUE(got_empty->bytes.empty());
  EXPECT_EQ(got_empty->media_type, "application/octet-stream");
  EXPECT_EQ(store->getAsset(*abc)->media_type, "text/plain");
}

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

TEST(SqliteStore, MissingAndMalformedAssetIds) {
  TempDir dir;
  auto store = openOrDie(dir);
  ASSERT_TRUE(store);
  const std::string absent = sha256Hex("never stored");
  Expected<Asset> missing = store->getAsset(absent);
  ASSERT_FALSE(missing);
  EXPECT_EQ(missing.status().code(), StatusCode::kNotFound);
  EXPECT_NE(missing.status().message().find(absent), std::string::npos);
  EXPECT_FALSE(store->hasAsset(absent));
  for (const std::string& bad :
       std::vector<std::string>{"", "abc", "../flexistickers.db", std::string(64, 'G'), std::string(64, 'A')}) {
    EXPECT_EQ(store->getAsset(bad).status().code(), StatusCode::kInvalidArgument) << bad;
    EXPECT_FALSE(store->hasAsset(bad)) << bad;
  }
  EXPECT_EQ(store->putAsset("x", "").status().code(), StatusCode::kInvalidArgument);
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

// ---- Sessions ---------------------------------------------------------------------------------------

TEST(SqliteStore, CreateLoadListDeleteSessions) {
  TempDir dir;
  auto store = openOrDie(dir);
  ASSERT_TRUE(store);
  const std::int64_t before = nowMs();
  ASSERT_TRUE(store->createSession("a", R"({"mesh":"h1"})"));
  ASSERT_TRUE(store->createSession("b", ""));
  const std::int64_t after = nowMs();

  Status dup = store->createSession("a", "{}");
  EXPECT_EQ(dup.code(), StatusCode::kFailedPrecondition);
  EXPECT_NE(dup.message().find("already exists"), std::string::npos) << dup.toString();

  Expected<SessionRecord> a = store->loadSession("a");
  ASSERT_TRUE(a) << a.status().toString();
  EXPECT_EQ(a->id, "a");
  EXPECT_EQ(a->meta_json, R"({"mesh":"h1"})");  // the duplicate create changed nothing
  EXPECT_EQ(a->last_revision, 0u);
  EXPECT_TRUE(a->journal.empty());
  EXPECT_FALSE(a->snapshot);
  EXPECT_GE(a->created_ms, before);
  EXPECT_LE(a->created_ms, after);
  EXPECT_EQ(store->loadSession("b")->meta_json, "");

  Expected<std::vector<SessionSummary>> list = store->listSessions();
  ASSERT_TRUE(list) << list.status().toString();
  ASSERT_EQ(list->size(), 2u);
  std::vector<std::string> ids{(*list)[0].id, (*list)[1].id};
  std::sort(ids.begin(), ids.end());
  EXPECT_EQ(ids, (std::vector<std::string>{"a", "b"}));

  ASSERT_TRUE(store->append("a", 0, "{}"));
  list = store->listSessions();
  ASSERT_TRUE(list);
  for (const SessionSummary& s : *list) EXPECT_EQ(s.last_revision, s.id == "a" ? 1u : 0u) << s.id;

  ASSERT_TRUE(store->deleteSession("a"));
  EXPECT_EQ(store->loadSession("a").status().code(), StatusCode::kNotFound);
  EXPECT_EQ(store->deleteSession("a").code(), StatusCode::kNotFound);
  EXPECT_EQ(store->listSessions()->size(), 1u);
  // The id is free again, with an empty journal (the old entries went with the session).
  ASSERT_TRUE(store->createSession("a", "new"));
  Expected<SessionRecord> fresh = store->loadSession("a");
  ASSERT_TRUE(fresh);
  EXPECT_TRUE(fresh->journal.empty());
  EXPECT_EQ(fresh->last_revision, 0u);
}

TEST(SqliteStore, SessionIdRulesAndUnknownSessions) {
  TempDir dir;
  auto store = openOrDie(dir);
  ASSERT_TRUE(store);
  EXPECT_EQ(store->createSession("", "{}").code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(store->createSession(std::string(kMaxSessionIdBytes + 1, 'x'), "{}").code(), StatusCode::kInvalidArgument);
  EXPECT_TRUE(store->createSession(std::string(kMaxSessionIdBytes, 'x'), "{}"));
  // Odd but legal ids are plain keys (no SQL or path meaning).
  EXPECT_TRUE(store->createSession("'; DROP TABLE sessions; --", "{}"));
  EXPECT_TRUE(store->loadSession("'; DROP TABLE sessions; --"));
  EXPECT_EQ(store->loadSession("nope").status().code(), StatusCode::kNotFound);
  EXPECT_EQ(store->append("nope", 0, "{}").status().code(), StatusCode::kNotFound);
  EXPECT_EQ(store->putSnapshot("nope", 1, "{}").code(), StatusCode::kNotFound);
  EXPECT_EQ(store->touch("nope").code(), StatusCode::kNotFound);
}

TEST(SqliteStore, TouchUpdatesLastActivity) {
  TempDir dir;
  auto store = openOrDie(dir);
  ASSERT_TRUE(store);
  ASSERT_TRUE(store->createSession("s", "{}"));
  const std::int64_t created = store->loadSession("s")->last_activity_ms;
  std::this_thread::sleep_for(std::chrono::milliseconds(5));
  ASSERT_TRUE(store->touch("s"));
  const std::int64_t touched = store->loadSession("s")->last_activity_ms;
  EXPECT_GT(touched, created);
  std::this_thread::sleep_for(std::chrono::milliseconds(5));
  ASSERT_TRUE(store->append("s", 0, "{}"));
  Expected<std::vector<SessionSummary>> list = store->listSessions();
  ASSERT_TRUE(list);
  EXPECT_GT((*list)[0].last_activity_ms, touched);
  EXPECT_EQ((*list)[0].created_ms, store->loadSession("s")->created_ms);
}

// ---- Journal ----------------------------------------------------------------------------------------

TEST(SqliteStore, JournalKeepsOrderAndRevisions) {
  TempDir dir;
  auto store = openOrDie(dir);
  ASSERT_TRUE(store);
  ASSERT_TRUE(store->createSession("s", "{}"));
  ASSERT_TRUE(store->createSession("other", "{}"));
  const std::int64_t before = nowMs();
  for (std::uint64_t r = 0; r < 20; ++r) {
    Expected<std::uint64_t> rev = store->append("s", r, cat({R"({"op":"move","i":)", std::to_string(r)}) + "}");
    ASSERT_TRUE(rev) << rev.status().toString();
    EXPECT_EQ(*rev, r + 1);
    if (r % 5 == 0) {
      ASSERT_TRUE(store->append("other", r / 5, "x"));  // interleaved, separate numbering
    }
  }
  const std::int64_t after = nowMs();
  Expected<SessionRecord> rec = store->loadSession("s");
  ASSERT_TRUE(rec) << rec.status().toString();
  EXPECT_EQ(rec->last_revision, 20u);
  ASSERT_EQ(rec->journal.size(), 20u);
  std::int64_t last_ms = 0;
  for (std::size_t i = 0; i < 20; ++i) {
    EXPECT_EQ(rec->journal[i].revision, i + 1);
    EXPECT_EQ(rec->journal[i].edit_json, cat({R"({"op":"move","i":)", std::to_string(i)}) + "}");
    EXPECT_GE(rec->journal[i].unix_ms, std::max(before, last_ms));
    EXPECT_LE(rec->journal[i].unix_ms, after);
    last_ms = rec->journal[i].unix_ms;
  }
  EXPECT_EQ(store->loadSession("other")->last_revision, 4u);
}

TEST(SqliteStore, WrongExpectedRevisionRefusedAndNothingWritten) {
  TempDir dir;
  auto store = openOrDie(dir);
  ASSERT_TRUE(store);
  ASSERT_TRUE(store->createSession("s", "{}"));
  for (std::uint64_t r = 0; r < 7; ++r) ASSERT_TRUE(store->append("s", r, cat({"e", std::to_string(r + 1)})));
  for (std::uint64_t stale : {0u, 3u, 6u, 8u, 100u}) {
    Expected<std::uint64_t> rev = store->append("s", stale, "intruder");
    ASSERT_FALSE(rev) << stale;
    EXPECT_EQ(rev.status().code(), StatusCode::kFailedPrecondition);
    EXPECT_NE(rev.status().message().find("current revision is 7"), std::string::npos) << rev.status().toString();
  }
  Expected<SessionRecord> rec = store->loadSession("s");
  ASSERT_TRUE(rec);
  EXPECT_EQ(rec->last_revision, 7u);
  ASSERT_EQ(rec->journal.size(), 7u);
  for (const JournalEntry& e : rec->journal) EXPECT_NE(e.edit_json, "intruder");
  EXPECT_EQ(*store->append("s", 7, "e8"), 8u);
}

TEST(SqliteStore, JsonSizeLimit) {
  TempDir dir;
  SqliteStoreOptions o;
  o.max_json_bytes = 100;
  auto store = openOrDie(dir, o);
  ASSERT_TRUE(store);
  EXPECT_EQ(store->createSession("s", std::string(101, 'm')).code(), StatusCode::kResourceExhausted);
  ASSERT_TRUE(store->createSession("s", std::string(100, 'm')));
  EXPECT_EQ(store->append("s", 0, std::string(101, 'e')).status().code(), StatusCode::kResourceExhausted);
  EXPECT_EQ(store->loadSession("s")->last_revision, 0u);
}

// ---- Snapshots --------------------------------------------------------------------------------------

TEST(SqliteStore, SnapshotReturnedWithLaterEntries) {
  TempDir dir;
  auto store = openOrDie(dir);
  ASSERT_TRUE(store);
  ASSERT_TRUE(store->createSession("s", "{}"));
  EXPECT_EQ(store->putSnapshot("s", 1, "{}").code(), StatusCode::kFailedPrecondition);  // empty journal
  for (std::uint64_t r = 0; r < 10; ++r) ASSERT_TRUE(store->append("s", r, cat({"e", std::to_string(r + 1)})));
  ASSERT_TRUE(store->putSnapshot("s", 4, "state@4"));
  ASSERT_TRUE(store->putSnapshot("s", 6, "state@6"));  // replaces the older one
  Expected<SessionRecord> rec = store->loadSession("s");
  ASSERT_TRUE(rec) << rec.status().toString();
  ASSERT_TRUE(rec->snapshot);
  EXPECT_EQ(rec->snapshot->revision, 6u);
  EXPECT_EQ(rec->snapshot->state_json, "state@6");
  EXPECT_GT(rec->snapshot->unix_ms, 0);
  ASSERT_EQ(rec->journal.size(), 10u);  // all entries, the app replays those after 6
  std::vector<std::string> after;
  for (const JournalEntry& e : rec->journal)
    if (e.revision > rec->snapshot->revision) after.push_back(e.edit_json);
  EXPECT_EQ(after, (std::vector<std::string>{"e7", "e8", "e9", "e10"}));

  EXPECT_EQ(store->putSnapshot("s", 5, "older").code(), StatusCode::kFailedPrecondition);
  EXPECT_EQ(store->putSnapshot("s", 11, "future").code(), StatusCode::kFailedPrecondition);
  EXPECT_EQ(store->putSnapshot("s", 0, "zero").code(), StatusCode::kFailedPrecondition);
  ASSERT_TRUE(store->putSnapshot("s", 6, "state@6 again"));  // same revision: replaced
  rec = store->loadSession("s");
  ASSERT_TRUE(rec);
  EXPECT_EQ(rec->snapshot->state_json, "state@6 again");
  ASSERT_TRUE(store->putSnapshot("s", 10, "state@10"));
  EXPECT_EQ(store->loadSession("s")->snapshot->revision, 10u);

  // Deleting the session drops its snapshot.
  ASSERT_TRUE(store->deleteSession("s"));
  ASSERT_TRUE(store->createSession("s", "{}"));
  EXPECT_FALSE(store->loadSession("s")->snapshot);
}

// ---- Asset references and deletion ------------------------------------------------------------------

TEST(SqliteStore, AssetRefsAreRecordedOnceAndListedSorted) {
  TempDir dir;
  auto store = openOrDie(dir);
  ASSERT_TRUE(store);
  Expected<std::string> x = store->putAsset("x bytes", "a/b");
  Expected<std::string> y = store->putAsset("y bytes", "a/b");
  ASSERT_TRUE(x && y);
  ASSERT_TRUE(store->createSession("s", "{}"));
  ASSERT_TRUE(store->createSession("t", "{}"));
  Expected<std::vector<std::string>> refs = store->assetRefs("s");
  ASSERT_TRUE(refs) << refs.status().toString();
  EXPECT_TRUE(refs->empty());
  EXPECT_TRUE(store->addAssetRefs("s", {}));  // only checks the session
  ASSERT_TRUE(store->addAssetRefs("s", {*y, *x, *y}));
  ASSERT_TRUE(store->addAssetRefs("s", {*x}));  // idempotent
  std::vector<std::string> sorted{*x, *y};
  std::sort(sorted.begin(), sorted.end());
  refs = store->assetRefs("s");
  ASSERT_TRUE(refs) << refs.status().toString();
  EXPECT_EQ(*refs, sorted);
  EXPECT_TRUE(store->assetRefs("t")->empty());  // per session
  // Durable: still there after a reopen.
  store.reset();
  store = openOrDie(dir);
  ASSERT_TRUE(store);
  EXPECT_EQ(*store->assetRefs("s"), sorted);
}

TEST(SqliteStore, AssetRefErrorsRecordNothing) {
  TempDir dir;
  auto store = openOrDie(dir);
  ASSERT_TRUE(store);
  Expected<std::string> x = store->putAsset("x bytes", "a/b");
  ASSERT_TRUE(x);
  ASSERT_TRUE(store->createSession("s", "{}"));
  const std::string absent = sha256Hex("never stored");

  Status unknown_session = store->addAssetRefs("nope", {*x});
  EXPECT_EQ(unknown_session.code(), StatusCode::kNotFound) << unknown_session.toString();
  EXPECT_EQ(store->addAssetRefs("nope", {}).code(), StatusCode::kNotFound);
  EXPECT_EQ(store->assetRefs("nope").status().code(), StatusCode::kNotFound);

  // All or nothing: the stored asset before the missing one is not recorded either.
  Status unknown_asset = store->addAssetRefs("s", {*x, absent});
  EXPECT_EQ(unknown_asset.code(), StatusCode::kNotFound) << unknown_asset.toString();
  EXPECT_NE(unknown_asset.message().find(absent), std::string::npos) << unknown_asset.toString();
  for (const std::string& bad :
       std::vector<std::string>{"", "abc", "../flexistickers.db", std::string(64, 'G'), std::string(64, 'A')}) {
    EXPECT_EQ(store->addAssetRefs("s", {*x, bad}).code(), StatusCode::kInvalidArgument) << bad;
  }
  EXPECT_TRUE(store->assetRefs("s")->empty());
  EXPECT_EQ(store->addAssetRefs("", {*x}).code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(store->addAssetRefs(std::string(kMaxSessionIdBytes + 1, 's'), {*x}).code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(store->assetRefs("").status().code(), StatusCode::kInvalidArgument);
}

TEST(SqliteStore, DeleteSessionRemovesOnlyAssetsNoOtherSessionUses) {
  TempDir dir;
  auto store = openOrDie(dir);
  ASSERT_TRUE(store);
  const std::string own_a = randomBytes(50'000, 10), own_b = randomBytes(50'000, 11);
  const std::string shared = randomBytes(50'000, 12), upload = randomBytes(50'000, 13);
  for (const std::string* bytes : {&own_a, &own_b, &shared, &upload}) ASSERT_TRUE(store->putAsset(*bytes, "a/b"));
  ASSERT_TRUE(store->createSession("a", "{}"));
  ASSERT_TRUE(store->createSession("b", "{}"));
  ASSERT_TRUE(store->createSession("bystander", "{}"));
  ASSERT_TRUE(store->addAssetRefs("a", {sha256Hex(own_a), sha256Hex(shared)}));
  ASSERT_TRUE(store->addAssetRefs("b", {sha256Hex(shared), sha256Hex(own_b)}));
  ASSERT_TRUE(store->append("a", 0, "{}"));

  // A session without references takes nothing with it.
  ASSERT_TRUE(store->deleteSession("bystander"));
  for (const std::string* bytes : {&own_a, &own_b, &shared, &upload}) expectAssetState(*store, dir, *bytes, true);

  ASSERT_TRUE(store->deleteSession("a"));
  expectAssetState(*store, dir, own_a, false);  // only a used it: row and file gone
  expectAssetState(*store, dir, shared, true);  // b still uses it
  expectAssetState(*store, dir, own_b, true);
  expectAssetState(*store, dir, upload, true);   // never referenced: never collected
  EXPECT_EQ(store->assetRefs("b")->size(), 2u);  // b's references untouched

  ASSERT_TRUE(store->deleteSession("b"));
  expectAssetState(*store, dir, shared, false);  // its last session is gone
  expectAssetState(*store, dir, own_b, false);
  expectAssetState(*store, dir, upload, true);
  EXPECT_EQ(filesIn(dir.path() / "assets").size(), 1u);

  // A reopen changes nothing (the upload has its row, so the orphan sweep keeps it).
  store.reset();
  store = openOrDie(dir);
  ASSERT_TRUE(store);
  expectAssetState(*store, dir, upload, true);
  expectAssetState(*store, dir, shared, false);
}

TEST(SqliteStore, CollectedAssetCanBeStoredAndReferencedAgain) {
  TempDir dir;
  auto store = openOrDie(dir);
  ASSERT_TRUE(store);
  const std::string bytes = randomBytes(10'000, 20);
  Expected<std::string> id = store->putAsset(bytes, "image/png");
  ASSERT_TRUE(id);
  ASSERT_TRUE(store->createSession("old", "{}"));
  ASSERT_TRUE(store->addAssetRefs("old", {*id}));
  ASSERT_TRUE(store->deleteSession("old"));
  expectAssetState(*store, dir, bytes, false);
  ASSERT_TRUE(store->createSession("new", "{}"));
  EXPECT_EQ(store->addAssetRefs("new", {*id}).code(), StatusCode::kNotFound);  // what the caller then does:
  Expected<std::string> again = store->putAsset(bytes, "image/jpeg");
  ASSERT_TRUE(again) << again.status().toString();
  EXPECT_EQ(*again, *id);
  ASSERT_TRUE(store->addAssetRefs("new", {*id}));
  expectAssetState(*store, dir, bytes, true);
  EXPECT_EQ(store->getAsset(*id)->media_type, "image/jpeg");  // a new asset: the new put's type
}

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
  EXPECT_EQ(sqlite3_column_int(st, 0), 2);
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

// ---- Reopening --------------------------------------------------------------------------------------

TEST(SqliteStore, ReopenKeepsEverything) {
  TempDir dir;
  std::string asset_id;
  const std::string asset = randomBytes(200'000, 3);
  {
    auto store = openOrDie(dir);
    ASSERT_TRUE(store);
    Expected<std::string> id = store->putAsset(asset, "image/jpeg");
    ASSERT_TRUE(id);
    asset_id = *id;
    ASSERT_TRUE(store->createSession("s1", R"({"asset":")" + asset_id + "\"}"));
    ASSERT_TRUE(store->createSession("s2", "{}"));
    for (std::uint64_t r = 0; r < 5; ++r) ASSERT_TRUE(store->append("s1", r, cat({"edit", std::to_string(r + 1)})));
    ASSERT_TRUE(store->putSnapshot("s1", 3, "snap3"));
    ASSERT_TRUE(store->append("s2", 0, "only"));
  }
  for (int round = 0; round < 2; ++round) {  // twice: a reopen must not change what it opens
    auto store = openOrDie(dir);
    ASSERT_TRUE(store);
    Expected<Asset> a = store->getAsset(asset_id);
    ASSERT_TRUE(a) << a.status().toString();
    EXPECT_TRUE(a->bytes == asset);
    EXPECT_EQ(a->media_type, "image/jpeg");
    Expected<SessionRecord> s1 = store->loadSession("s1");
    ASSERT_TRUE(s1) << s1.status().toString();
    EXPECT_EQ(s1->meta_json, R"({"asset":")" + asset_id + "\"}");
    ASSERT_EQ(s1->journal.size(), 5u + round);  // + the append of the previous round
    EXPECT_EQ(s1->journal[4].edit_json, "edit5");
    ASSERT_TRUE(s1->snapshot);
    EXPECT_EQ(s1->snapshot->revision, 3u);
    EXPECT_EQ(s1->snapshot->state_json, "snap3");
    EXPECT_EQ(store->loadSession("s2")->journal.at(0).edit_json, "only");
    EXPECT_EQ(store->listSessions()->size(), 2u);
    // The journal continues where it stopped.
    EXPECT_EQ(store->append("s1", 5 + round, "more").status().toString(), "ok");
  }
}

TEST(SqliteStore, TwoStoresOnOneDirectoryStayConsistent) {
  // Not the intended deployment, but SQLite's locking must keep the compare-and-set exact.
  TempDir dir;
  auto a = openOrDie(dir);
  auto b = openOrDie(dir);
  ASSERT_TRUE(a && b);
  ASSERT_TRUE(a->createSession("s", "{}"));
  ASSERT_TRUE(a->append("s", 0, "from a"));
  EXPECT_EQ(b->append("s", 0, "from b").status().code(), StatusCode::kFailedPrecondition);
  ASSERT_TRUE(b->append("s", 1, "from b"));
  Expected<SessionRecord> rec = a->loadSession("s");
  ASSERT_TRUE(rec);
  ASSERT_EQ(rec->journal.size(), 2u);
  EXPECT_EQ(rec->journal[1].edit_json, "from b");
}

}  // namespace
}  // namespace flexi::server
