// The SessionStore contract (server/store/session_store.h), once per backend: SQLite always,
// PostgreSQL when FLEXI_TEST_POSTGRES names a server (the ctest store.postgresql starts one;
// without it those cases skip with the reason). What only one backend has (SQLite's files and
// migrations, PostgreSQL's connections) is tested in sqlite_store_*_test.cpp / postgres_store_*_test.cpp.

#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <latch>
#include <map>
#include <mutex>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "server/store/sha256.h"
#include "tests/server/store/store_backends.h"
#include "tests/server/store/store_test_util.h"

namespace flexi::server {
namespace {

using testing::Backend;
using testing::cat;
using testing::SessionStoreContract;
using testing::StoreLimits;

std::int64_t nowMs() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(std::chrono::system_clock::now().time_since_epoch())
      .count();
}

std::string randomBytes(std::size_t n, unsigned seed) {
  std::mt19937 rng(seed);
  std::string s(n, '\0');
  for (char& c : s) c = static_cast<char>(rng() & 0xff);
  return s;
}

std::string editFor(std::uint64_t revision) {
  return cat({R"({"op":"move_constraint","sticker":"s1","constraint":"c2","image":[)", std::to_string(revision),
              R"(.25,417.5]})"});
}

void appendN(SessionStore& store, const std::string& id, std::uint64_t from, std::uint64_t n) {
  for (std::uint64_t r = from; r < from + n; ++r) {
    auto rev = store.append(id, r, editFor(r + 1));
    ASSERT_TRUE(rev) << rev.status().toString();
    ASSERT_EQ(*rev, r + 1);
  }
}

// ---- Assets -----------------------------------------------------------------------------------------

TEST_P(SessionStoreContract, AssetRoundTripAndKnownIds) {
  auto store = open();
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

TEST_P(SessionStoreContract, SameBytesStoredOnceAndTheFirstMediaTypeStays) {
  auto store = open();
  ASSERT_TRUE(store);
  const std::string bytes = randomBytes(100'000, 2);
  Expected<std::string> a = store->putAsset(bytes, "image/png");
  ASSERT_TRUE(a) << a.status().toString();
  Expected<std::string> b = store->putAsset(bytes, "image/jpeg");  // same bytes: no-op, first type stays
  ASSERT_TRUE(b) << b.status().toString();
  EXPECT_EQ(*a, *b);
  EXPECT_EQ(home().storedAssetCount(), 1u);
  EXPECT_EQ(store->getAsset(*a)->media_type, "image/png");
  ASSERT_TRUE(store->putAsset(bytes + "!", "image/png"));  // other bytes: a second asset
  EXPECT_EQ(home().storedAssetCount(), 2u);
}

TEST_P(SessionStoreContract, MissingAndMalformedAssetIds) {
  auto store = open();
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
  EXPECT_EQ(store->putAsset("x", std::string(256, 't')).status().code(), StatusCode::kInvalidArgument);
}

TEST_P(SessionStoreContract, AssetSizeLimit) {
  StoreLimits limits;
  limits.max_asset_bytes = 1000;
  auto store = open(limits);
  ASSERT_TRUE(store);
  EXPECT_EQ(store->putAsset(std::string(1001, 'x'), "a/b").status().code(), StatusCode::kResourceExhausted);
  EXPECT_EQ(home().storedAssetCount(), 0u);
  ASSERT_TRUE(store->putAsset(std::string(1000, 'x'), "a/b"));
}

// ---- Sessions ---------------------------------------------------------------------------------------

TEST_P(SessionStoreContract, CreateLoadListDeleteSessions) {
  auto store = open();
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

TEST_P(SessionStoreContract, ListIsOldestFirstThenById) {
  auto store = open();
  ASSERT_TRUE(store);
  for (const char* id : {"m", "c", "x"}) {
    ASSERT_TRUE(store->createSession(id, "{}"));
    std::this_thread::sleep_for(std::chrono::milliseconds(3));
  }
  Expected<std::vector<SessionSummary>> list = store->listSessions();
  ASSERT_TRUE(list) << list.status().toString();
  ASSERT_EQ(list->size(), 3u);
  EXPECT_EQ((*list)[0].id, "m");
  EXPECT_EQ((*list)[1].id, "c");
  EXPECT_EQ((*list)[2].id, "x");
  for (std::size_t i = 1; i < list->size(); ++i) EXPECT_LE((*list)[i - 1].created_ms, (*list)[i].created_ms);
}

TEST_P(SessionStoreContract, SessionIdRulesAndUnknownSessions) {
  auto store = open();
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
  EXPECT_EQ(store->deleteSession("").code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(store->loadSession(std::string(kMaxSessionIdBytes + 1, 'y')).status().code(), StatusCode::kInvalidArgument);
}

TEST_P(SessionStoreContract, IdsAndJsonAreKeptByteForByte) {
  // The store never parses what it keeps: multibyte UTF-8 and quotes come back exactly.
  auto store = open();
  ASSERT_TRUE(store);
  const std::string id = "s\xc3\xa9ssion \"\xe2\x9c\x93\" \\ %";
  const std::string meta = "{\"name\":\"mug \xf0\x9f\x8d\xb5\",\"esc\":\"\\u0000\\n\"}";
  ASSERT_TRUE(store->createSession(id, meta));
  ASSERT_TRUE(store->append(id, 0, meta));
  ASSERT_TRUE(store->putSnapshot(id, 1, meta));
  Expected<SessionRecord> rec = store->loadSession(id);
  ASSERT_TRUE(rec) << rec.status().toString();
  EXPECT_EQ(rec->id, id);
  EXPECT_EQ(rec->meta_json, meta);
  ASSERT_EQ(rec->journal.size(), 1u);
  EXPECT_EQ(rec->journal[0].edit_json, meta);
  EXPECT_EQ(rec->snapshot->state_json, meta);
  EXPECT_EQ(store->listSessions()->at(0).id, id);
}

TEST_P(SessionStoreContract, TouchUpdatesLastActivity) {
  auto store = open();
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

TEST_P(SessionStoreContract, JournalKeepsOrderAndRevisions) {
  auto store = open();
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

TEST_P(SessionStoreContract, WrongExpectedRevisionRefusedAndNothingWritten) {
  auto store = open();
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
  EXPECT_EQ(store->append("s", UINT64_MAX, "x").status().code(), StatusCode::kInvalidArgument);
}

TEST_P(SessionStoreContract, JsonSizeLimit) {
  StoreLimits limits;
  limits.max_json_bytes = 100;
  auto store = open(limits);
  ASSERT_TRUE(store);
  EXPECT_EQ(store->createSession("s", std::string(101, 'm')).code(), StatusCode::kResourceExhausted);
  ASSERT_TRUE(store->createSession("s", std::string(100, 'm')));
  EXPECT_EQ(store->append("s", 0, std::string(101, 'e')).status().code(), StatusCode::kResourceExhausted);
  EXPECT_EQ(store->loadSession("s")->last_revision, 0u);
  ASSERT_TRUE(store->append("s", 0, std::string(100, 'e')));
  EXPECT_EQ(store->putSnapshot("s", 1, std::string(101, 's')).code(), StatusCode::kResourceExhausted);
  EXPECT_FALSE(store->loadSession("s")->snapshot);
}

// ---- Snapshots and compaction -------------------------------------------------------------------------

TEST_P(SessionStoreContract, SnapshotReturnedWithLaterEntries) {
  auto store = open();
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

TEST_P(SessionStoreContract, CompactionDeletesOnlyWhatTheSnapshotCovers) {
  auto store = open();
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
  auto past = store->compactJournal("s", 7);  // past the snapshot: refused, nothing deleted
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
  EXPECT_EQ(store->putSnapshot("s", 10, "old").code(), StatusCode::kFailedPrecondition);
  ASSERT_NO_FATAL_FAILURE(appendN(*store, "s", 12, 1));
  EXPECT_EQ(store->loadSession("s")->journal.at(0).revision, 13u);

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

TEST_P(SessionStoreContract, CompactedJournalSurvivesReopenAndDelete) {
  {
    auto store = open();
    ASSERT_TRUE(store);
    ASSERT_TRUE(store->createSession("s", "{}"));
    ASSERT_NO_FATAL_FAILURE(appendN(*store, "s", 0, 20));
    ASSERT_TRUE(store->putSnapshot("s", 15, "state@15"));
    ASSERT_EQ(*store->compactJournal("s", 15), 15u);
  }
  auto store = open();
  ASSERT_TRUE(store);
  auto rec = store->loadSession("s");
  ASSERT_TRUE(rec) << rec.status().toString();
  EXPECT_EQ(rec->last_revision, 20u);
  ASSERT_EQ(rec->journal.size(), 5u);
  EXPECT_EQ(rec->journal.front().revision, 16u);
  EXPECT_EQ(rec->snapshot->state_json, "state@15");
  EXPECT_EQ(store->listSessions()->at(0).last_revision, 20u);
  ASSERT_TRUE(store->deleteSession("s"));
  EXPECT_EQ(store->compactJournal("s", 1).status().code(), StatusCode::kNotFound);
}

// ---- Asset references and deletion ------------------------------------------------------------------

/// Stored completely or not at all, seen through the store and beside it.
void expectAssetState(SessionStore& store, testing::StoreHome& home, const std::string& bytes, bool stored) {
  const std::string id = sha256Hex(bytes);
  home.expectAssetStored(id, stored);
  EXPECT_EQ(store.hasAsset(id), stored) << id;
  Expected<Asset> a = store.getAsset(id);
  if (stored) {
    ASSERT_TRUE(a) << a.status().toString();
    EXPECT_TRUE(a->bytes == bytes) << id;
  } else {
    EXPECT_EQ(a.status().code(), StatusCode::kNotFound) << a.status().toString();
  }
}

TEST_P(SessionStoreContract, AssetRefsAreRecordedOnceAndListedSorted) {
  auto store = open();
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
  store.reset();                                // durable: still there after a reopen
  store = open();
  ASSERT_TRUE(store);
  EXPECT_EQ(*store->assetRefs("s"), sorted);
}

TEST_P(SessionStoreContract, AssetRefErrorsRecordNothing) {
  auto store = open();
  ASSERT_TRUE(store);
  Expected<std::string> x = store->putAsset("x bytes", "a/b");
  ASSERT_TRUE(x);
  ASSERT_TRUE(store->createSession("s", "{}"));
  const std::string absent = sha256Hex("never stored");

  Status unknown_session = store->addAssetRefs("nope", {*x});
  EXPECT_EQ(unknown_session.code(), StatusCode::kNotFound) << unknown_session.toString();
  EXPECT_EQ(store->addAssetRefs("nope", {}).code(), StatusCode::kNotFound);
  EXPECT_EQ(store->assetRefs("nope").status().code(), StatusCode::kNotFound);

  // All or nothing: the stored asset next to the missing one is not recorded either.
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

TEST_P(SessionStoreContract, DeleteSessionRemovesOnlyAssetsNoOtherSessionUses) {
  auto store = open();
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
  for (const std::string* bytes : {&own_a, &own_b, &shared, &upload}) expectAssetState(*store, home(), *bytes, true);

  ASSERT_TRUE(store->deleteSession("a"));
  expectAssetState(*store, home(), own_a, false);  // only a used it
  expectAssetState(*store, home(), shared, true);  // b still uses it
  expectAssetState(*store, home(), own_b, true);
  expectAssetState(*store, home(), upload, true);  // never referenced: never collected
  EXPECT_EQ(store->assetRefs("b")->size(), 2u);    // b's references untouched

  ASSERT_TRUE(store->deleteSession("b"));
  expectAssetState(*store, home(), shared, false);  // its last session is gone
  expectAssetState(*store, home(), own_b, false);
  expectAssetState(*store, home(), upload, true);
  EXPECT_EQ(home().storedAssetCount(), 1u);

  store.reset();  // a reopen changes nothing
  store = open();
  ASSERT_TRUE(store);
  expectAssetState(*store, home(), upload, true);
  expectAssetState(*store, home(), shared, false);
}

TEST_P(SessionStoreContract, CollectedAssetCanBeStoredAndReferencedAgain) {
  auto store = open();
  ASSERT_TRUE(store);
  const std::string bytes = randomBytes(10'000, 20);
  Expected<std::string> id = store->putAsset(bytes, "image/png");
  ASSERT_TRUE(id);
  ASSERT_TRUE(store->createSession("old", "{}"));
  ASSERT_TRUE(store->addAssetRefs("old", {*id}));
  ASSERT_TRUE(store->deleteSession("old"));
  expectAssetState(*store, home(), bytes, false);
  ASSERT_TRUE(store->createSession("new", "{}"));
  EXPECT_EQ(store->addAssetRefs("new", {*id}).code(), StatusCode::kNotFound);  // what the caller then does:
  Expected<std::string> again = store->putAsset(bytes, "image/jpeg");
  ASSERT_TRUE(again) << again.status().toString();
  EXPECT_EQ(*again, *id);
  ASSERT_TRUE(store->addAssetRefs("new", {*id}));
  expectAssetState(*store, home(), bytes, true);
  EXPECT_EQ(store->getAsset(*id)->media_type, "image/jpeg");  // a new asset: the new put's type
}

// ---- Reopening and several stores -----------------------------------------------------------------

TEST_P(SessionStoreContract, ReopenKeepsEverything) {
  std::string asset_id;
  const std::string asset = randomBytes(200'000, 3);
  {
    auto store = open();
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
    auto store = open();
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
    EXPECT_EQ(store->append("s1", 5 + round, "more").status().toString(), "ok");  // goes on where it stopped
  }
}

TEST_P(SessionStoreContract, TwoStoresOnOneBackendStayConsistent) {
  auto a = open();
  auto b = open();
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

TEST_P(SessionStoreContract, TwoNodesRacingOnOneSessionExactlyOneWinsEachRevision) {
  // Two stores ("nodes", as two server processes would be) with two writer threads each, all
  // appending to one session with optimistic revisions: read the last revision, append on it,
  // retry on kFailedPrecondition. Every revision must have exactly one winner, whose edit is the
  // one stored under it.
  auto node_a = open();
  auto node_b = open();
  ASSERT_TRUE(node_a && node_b);
  ASSERT_TRUE(node_a->createSession("s", "{}"));
  constexpr int kWritersPerNode = 2;
  constexpr int kWinsPerWriter = 15;
  std::mutex mu;
  std::map<std::uint64_t, std::string> winners;  // revision -> the edit that won it
  std::atomic<int> conflicts{0}, failures{0};
  std::latch start(2 * kWritersPerNode);
  std::vector<std::thread> threads;
  for (int w = 0; w < 2 * kWritersPerNode; ++w) {
    SessionStore* store = w % 2 == 0 ? node_a.get() : node_b.get();
    threads.emplace_back([&, store, w] {
      start.arrive_and_wait();
      int wins = 0;
      for (int attempt = 0; wins < kWinsPerWriter && attempt < 2000; ++attempt) {
        Expected<SessionRecord> rec = store->loadSession("s");
        if (!rec) {
          ++failures;
          return;
        }
        const std::string edit = cat({"writer ", std::to_string(w), " attempt ", std::to_string(attempt)});
        Expected<std::uint64_t> rev = store->append("s", rec->last_revision, edit);
        if (rev) {
          std::lock_guard lock(mu);
          if (!winners.emplace(*rev, edit).second) ++failures;  // a second winner of one revision
          ++wins;
        } else if (rev.status().code() == StatusCode::kFailedPrecondition) {
          ++conflicts;
        } else {
          ++failures;
          return;
        }
      }
    });
  }
  for (std::thread& t : threads) t.join();
  EXPECT_EQ(failures, 0);
  const std::uint64_t total = 2 * kWritersPerNode * kWinsPerWriter;
  ASSERT_EQ(winners.size(), total);
  Expected<SessionRecord> rec = node_b->loadSession("s");
  ASSERT_TRUE(rec) << rec.status().toString();
  EXPECT_EQ(rec->last_revision, total);
  ASSERT_EQ(rec->journal.size(), total);
  for (std::uint64_t r = 1; r <= total; ++r) {
    EXPECT_EQ(rec->journal[r - 1].revision, r);
    EXPECT_EQ(rec->journal[r - 1].edit_json, winners[r]) << "revision " << r;
  }
  RecordProperty("conflicts", conflicts.load());
}

INSTANTIATE_TEST_SUITE_P(Backends, SessionStoreContract, ::testing::Values(Backend::kSqlite, Backend::kPostgres),
                         [](const ::testing::TestParamInfo<Backend>& info) {
                           return std::string(testing::backendName(info.param));
                         });

}  // namespace
}  // namespace flexi::server
