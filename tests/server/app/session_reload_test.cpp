// Bounded journals (issue 16) and the one edit path (issue 15): a session's history is written as
// a snapshot and the journal it covers compacted; a reload (snapshot + the entries after it, through
// EditHistory::prepare / commit like a live edit) is indistinguishable from a session that never
// left memory: same revision, states, undo/redo results, and answers to repeated request ids.
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <memory>
#include <string>

#include "server/app/api.h"
#include "server/app/session_manager.h"
#include "server/app/session_state.h"
#include "server/store/sqlite_store.h"
#include "tests/server/app/edit_script.h"

namespace flexi::server {
namespace {

using nlohmann::json;
using test::kGridMesh;
using test::scriptEdit;

// The outcome of one edit, comparable between a session and its twin.
struct Outcome {
  bool ok = false;
  StatusCode code = StatusCode::kOk;
  uint64_t revision = 0;
  std::string created;
  bool repeated = false;
  bool operator==(const Outcome&) const = default;
};
std::ostream& operator<<(std::ostream& os, const Outcome& o) {
  return os << (o.ok ? "ok" : "error ") << static_cast<int>(o.code) << " r" << o.revision << " '" << o.created
            << "'" << (o.repeated ? " repeated" : "");
}

Outcome applyTo(EditHistory& h, const json& edit) {
  auto p = test::prepare(h, edit, kGridMesh);
  if (!p) return {false, p.status().code(), 0, {}, false};
  const bool repeated = p->kind == PreparedEdit::Kind::kRepeat;
  const EditAnswer a = h.commit(std::move(p).value());
  return {true, StatusCode::kOk, a.revision, a.created, repeated};
}

Outcome applyTo(LiveSession& s, const json& edit) {
  auto r = s.edit(edit);
  if (!r) return {false, r.status().code(), 0, {}, false};
  return {true, StatusCode::kOk, r->revision, r->created, r->repeated};
}

std::string dumpOf(const EditHistory& h) { return toSnapshotJson(h).dump(); }

// ---- EditHistory snapshots, pure ------------------------------------------------------------------

TEST(HistorySnapshot, ARestoredHistoryAnswersEveryLaterEditAsTheOriginal) {
  for (const size_t max_states : {size_t{1000}, size_t{12}}) {
    SCOPED_TRACE("max_states " + std::to_string(max_states));
    EditHistory h({}, max_states);
    size_t k = 0;
    for (int round = 0; round < 12; ++round) {
      for (const size_t end = k + 97; k < end; ++k) applyTo(h, scriptEdit(k));
      const std::string text = dumpOf(h);
      auto restored = historyFromSnapshotJson(text, max_states);
      ASSERT_TRUE(restored) << restored.status().toString();
      EXPECT_EQ(dumpOf(*restored), text);
      EXPECT_EQ(restored->revision(), h.revision());
      EXPECT_EQ(restored->canUndo(), h.canUndo());
      EXPECT_EQ(restored->canRedo(), h.canRedo());
      EXPECT_EQ(toJson(restored->current()), toJson(h.current()));
      // Both go on in lockstep: the same answers (the drag in progress merges on both sides, a
      // remembered request is a repeat on both), the same history after.
      EditHistory copy = h;
      for (size_t i = k; i < k + 40; ++i) {
        const Outcome a = applyTo(copy, scriptEdit(i)), b = applyTo(*restored, scriptEdit(i));
        ASSERT_EQ(a, b) << "edit " << i << ": " << scriptEdit(i).dump();
      }
      EXPECT_EQ(dumpOf(*restored), dumpOf(copy));
    }
    EXPECT_GT(h.revision(), 1000u);
  }
}

TEST(HistorySnapshot, KeepsEveryStateAndTheRememberedRequests) {
  EditHistory h;
  for (size_t k = 0; k < 400; ++k) applyTo(h, scriptEdit(k));
  const json doc = toSnapshotJson(h);
  EXPECT_EQ(doc["v"], kHistorySnapshotVersion);
  EXPECT_EQ(doc["revision"], h.revision());
  EXPECT_EQ(doc["states"].size(), h.stateCount());
  EXPECT_GT(h.stateCount(), 20u);
  // Shared tables: far fewer constraint records than constraints over all states.
  size_t constraints = 0;
  for (size_t i = 0; i < h.stateCount(); ++i)
    for (const StickerSpec& s : h.state(i).stickers) constraints += s.constraints.size();
  EXPECT_LT(doc["constraints"].size() * 3, constraints);
  auto restored = historyFromSnapshotJson(doc.dump());
  ASSERT_TRUE(restored) << restored.status().toString();
  for (size_t i = 0; i < h.stateCount(); ++i) EXPECT_EQ(toJson(restored->state(i)), toJson(h.state(i))) << i;
  for (const char* request : {"k0", "k5", "d3", "u10"}) {
    ASSERT_TRUE(h.answerFor(request)) << request;
    ASSERT_TRUE(restored->answerFor(request)) << request;
    EXPECT_EQ(restored->answerFor(request)->revision, h.answerFor(request)->revision);
    EXPECT_EQ(restored->answerFor(request)->created, h.answerFor(request)->created);
  }
  EXPECT_EQ(restored->answerFor("k5")->created, "c6");
}

TEST(HistorySnapshot, BadSnapshotsAreClearErrorsNotCrashes) {
  EditHistory h;
  for (size_t k = 0; k < 60; ++k) applyTo(h, scriptEdit(k));
  const json good = toSnapshotJson(h);
  auto fails = [](const std::string& text, const std::string& needle) {
    auto r = historyFromSnapshotJson(text);
    ASSERT_FALSE(r) << text.substr(0, 200);
    EXPECT_EQ(r.status().code(), StatusCode::kParseError);
    EXPECT_NE(r.status().message().find("history snapshot"), std::string::npos) << r.status().message();
    EXPECT_NE(r.status().message().find(needle), std::string::npos) << r.status().message();
  };
  fails("", "not valid JSON");
  fails("state@6", "not valid JSON");
  fails("[]", "JSON object");
  json no_v = good;
  no_v.erase("v");
  fails(no_v.dump(), "no version");
  json newer = good;
  newer["v"] = 2;
  fails(newer.dump(), "version 2");
  // Stored data is not trusted with the stack: deep nesting is refused by the bounded parser.
  fails(std::string(100000, '[') + std::string(100000, ']'), "nested deeper");
  json bad_index = good;
  bad_index["states"][0]["stickers"] = {12345};
  fails(bad_index.dump(), "states[0].stickers[0]");
  json bad_cursor = good;
  bad_cursor["cursor"] = good["states"].size();
  fails(bad_cursor.dump(), "cursor");
  json no_states = good;
  no_states["states"] = json::array();
  fails(no_states.dump(), "at least one state");
  json bad_constraint = good;
  bad_constraint["constraints"][0]["mesh"] = {{"face", 1}, {"bary", {0.9, 0.9, 0.9}}};
  fails(bad_constraint.dump(), "constraints[0]");
  json bad_request = good;
  bad_request["requests"] = {{"k0", -1, ""}};
  fails(bad_request.dump(), "requests[0]");
  fails(R"({"v": 1, "v": 1})", "duplicate key");
}

TEST(HistorySnapshot, PrepareIsTheOneEditPath) {
  EditHistory h;
  // Nothing changes until commit; a refused edit never changes anything.
  auto undo = test::prepare(h, {{"op", "undo"}}, kGridMesh);
  ASSERT_FALSE(undo);
  EXPECT_EQ(undo.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_EQ(undo.status().message(), "nothing to undo");
  auto fields = test::prepare(h, {{"op", "redo"}, {"x", 1}}, kGridMesh);
  ASSERT_FALSE(fields);
  EXPECT_EQ(fields.status().message(), "redo takes no fields");
  EXPECT_EQ(test::prepare(h, json::array(), kGridMesh).status().message(), "an edit is a JSON object with a string \"op\"");
  EXPECT_EQ(test::prepare(h, {{"op", "undo"}, {"request", ""}}, kGridMesh).status().message(),
            "request: a request id is 1 to 64 bytes");
  auto add = test::prepare(h, scriptEdit(0), kGridMesh);
  ASSERT_TRUE(add) << add.status().toString();
  EXPECT_EQ(add->kind, PreparedEdit::Kind::kApply);
  EXPECT_EQ(add->request, "k0");
  EXPECT_EQ(protocol::toJson(add->edit).dump(), scriptEdit(0).dump());  // as sent, request id included
  EXPECT_EQ(h.revision(), 0u);
  EXPECT_EQ(h.commit(std::move(add).value()).created, "s1");
  auto again = test::prepare(h, scriptEdit(0), kGridMesh);
  ASSERT_TRUE(again);
  EXPECT_EQ(again->kind, PreparedEdit::Kind::kRepeat);
  EXPECT_EQ(again->first.revision, 1u);
  EXPECT_EQ(h.commit(std::move(again).value()).revision, 1u);
  EXPECT_EQ(h.revision(), 1u);
  auto u = test::prepare(h, {{"request", "r"}, {"op", "undo"}}, kGridMesh);
  ASSERT_TRUE(u);
  EXPECT_EQ(u->kind, PreparedEdit::Kind::kUndo);
  EXPECT_EQ(protocol::toJson(u->edit).dump(), R"({"op":"undo","request":"r"})");
  auto drag = test::prepare(h, scriptEdit(8), kGridMesh);
  EXPECT_FALSE(drag);  // no constraint c3 yet
}

// ---- Live sessions over SQLite ---------------------------------------------------------------------

class Dir {
 public:
  Dir()
      : path_(std::filesystem::temp_directory_path() /
              ("flexi_reload_" + std::to_string(::getpid()) + "_" +
               ::testing::UnitTest::GetInstance()->current_test_info()->name())) {
    std::filesystem::remove_all(path_);
  }
  ~Dir() { std::filesystem::remove_all(path_); }
  std::string sub(const std::string& name) const { return (path_ / name).string(); }

 private:
  std::filesystem::path path_;
};

ManagerOptions options(uint64_t every, bool on_unload) {
  ManagerOptions o;
  o.texturing.atlas_size = 256;
  o.texturing.renderer.kind = render::RendererKind::kCpu;
  o.snapshot_every_revisions = every;
  o.snapshot_tail_bytes = 0;
  o.snapshot_tail_fraction = 0;
  o.snapshot_on_unload = on_unload;
  return o;
}

std::unique_ptr<SessionManager> manager(const std::string& dir, const ManagerOptions& o) {
  auto store = openSqliteStore(dir);
  EXPECT_TRUE(store) << store.status().toString();
  if (!store) return nullptr;
  return std::make_unique<SessionManager>(std::move(store).value(), o);
}

// Runs script edits [from, to) on the session and its twin, which must answer alike.
void lockstep(LiveSession& s, LiveSession& twin, size_t from, size_t to) {
  for (size_t k = from; k < to; ++k) {
    const Outcome a = applyTo(s, scriptEdit(k)), b = applyTo(twin, scriptEdit(k));
    ASSERT_EQ(a, b) << "edit " << k << ": " << scriptEdit(k).dump();
  }
}

void expectSame(LiveSession& s, LiveSession& twin) {
  EXPECT_EQ(s.revision(), twin.revision());
  EXPECT_EQ(dumpOf(s.history()), dumpOf(twin.history())) << "the histories differ";
  json a = s.describe(), b = twin.describe();
  for (const char* key : {"revision", "state", "can_undo", "can_redo"}) EXPECT_EQ(a[key], b[key]) << key;
}

TEST(SessionReload, AReloadedSessionIsIndistinguishableFromOneThatNeverRestarted) {
  Dir dir;
  // The twin never restarts and never snapshots; the session snapshots every 64 revisions and does
  // not snapshot at unload, so its reload is a snapshot plus a journal tail.
  auto twins = manager(dir.sub("twin"), options(0, false));
  ASSERT_TRUE(twins);
  auto twin = twins->create(test::gridObj(), "obj");
  ASSERT_TRUE(twin) << twin.status().toString();
  std::string id;
  {
    auto sessions = manager(dir.sub("store"), options(64, false));
    ASSERT_TRUE(sessions);
    auto s = sessions->create(test::gridObj(), "obj");
    ASSERT_TRUE(s) << s.status().toString();
    id = (*s)->id();
    ASSERT_NO_FATAL_FAILURE(lockstep(**s, **twin, 0, 700));
    sessions->flushSnapshots();
    const auto stats = sessions->snapshotStats();
    EXPECT_GE(stats.written, 5u);
    EXPECT_EQ(stats.failed, 0u);
    auto rec = sessions->store().loadSession(id);
    ASSERT_TRUE(rec) << rec.status().toString();
    ASSERT_TRUE(rec->snapshot);
    EXPECT_EQ(rec->last_revision, (*s)->revision());
    EXPECT_GT(rec->snapshot->revision, rec->last_revision - 64);
    // Compacted: only the tail after the snapshot is left.
    ASSERT_FALSE(rec->journal.empty());
    EXPECT_EQ(rec->journal.front().revision, rec->snapshot->revision + 1);
    EXPECT_EQ(stats.compacted, rec->snapshot->revision);
    EXPECT_EQ(rec->journal.back().revision, rec->last_revision);
    // An operator sees the same in /metrics.
    Api api(*sessions, {});
    const auto metrics = std::get<Response>(api.handle(Request{http::verb::get, "/metrics", 11}));
    ASSERT_EQ(metrics.result_int(), 200u);
    EXPECT_NE(metrics.body().find("\nflexi_snapshots_written_total " + std::to_string(stats.written) + "\n"),
              std::string::npos)
        << metrics.body();
    EXPECT_NE(metrics.body().find("\nflexi_journal_entries_compacted_total " + std::to_string(stats.compacted) + "\n"),
              std::string::npos)
        << metrics.body();
    EXPECT_NE(metrics.body().find("\nflexi_snapshot_failures_total 0\n"), std::string::npos) << metrics.body();
    // The twin's journal is whole.
    EXPECT_EQ(twins->store().loadSession((*twin)->id())->journal.size(), (*twin)->revision());
  }
  {
    auto sessions = manager(dir.sub("store"), options(64, false));
    ASSERT_TRUE(sessions);
    auto s = sessions->get(id);
    ASSERT_TRUE(s) << s.status().toString();
    ASSERT_NO_FATAL_FAILURE(expectSame(**s, **twin));
    // The same answers from here on: undo/redo through the restored states, a drag merging, the
    // request ids remembered before the restart answered as repeats with their first answers.
    ASSERT_NO_FATAL_FAILURE(lockstep(**s, **twin, 700, 900));
    for (const char* request : {"k5", "u40", "d42"}) {
      const json resend = {{"op", "undo"}, {"request", request}};
      const Outcome a = applyTo(**s, resend), b = applyTo(**twin, resend);
      EXPECT_EQ(a, b) << request;
      EXPECT_TRUE(a.repeated) << request;
    }
    EXPECT_EQ(applyTo(**s, {{"op", "undo"}, {"request", "k5"}}).created, "c6");
    ASSERT_NO_FATAL_FAILURE(expectSame(**s, **twin));
  }
  // A second restart, from a snapshot written after the first.
  auto sessions = manager(dir.sub("store"), options(64, false));
  ASSERT_TRUE(sessions);
  auto s = sessions->get(id);
  ASSERT_TRUE(s) << s.status().toString();
  ASSERT_NO_FATAL_FAILURE(expectSame(**s, **twin));
  ASSERT_NO_FATAL_FAILURE(lockstep(**s, **twin, 900, 1000));
  ASSERT_NO_FATAL_FAILURE(expectSame(**s, **twin));
}

TEST(SessionReload, ACleanStopSnapshotsEverySessionSoTheNextStartReplaysNothing) {
  Dir dir;
  std::string id;
  uint64_t revision = 0;
  std::string history;
  {
    auto sessions = manager(dir.sub("store"), options(1000, true));
    ASSERT_TRUE(sessions);
    auto s = sessions->create(test::gridObj(), "obj");
    ASSERT_TRUE(s) << s.status().toString();
    id = (*s)->id();
    for (size_t k = 0; k < 300; ++k) applyTo(**s, scriptEdit(k));
    revision = (*s)->revision();
    history = dumpOf((*s)->history());
    EXPECT_EQ(sessions->store().loadSession(id)->journal.size(), revision);  // below the period
  }
  auto sessions = manager(dir.sub("store"), options(1000, true));
  ASSERT_TRUE(sessions);
  auto rec = sessions->store().loadSession(id);
  ASSERT_TRUE(rec);
  ASSERT_TRUE(rec->snapshot);
  EXPECT_EQ(rec->snapshot->revision, revision);
  EXPECT_TRUE(rec->journal.empty());
  auto s = sessions->get(id);
  ASSERT_TRUE(s) << s.status().toString();
  EXPECT_EQ((*s)->revision(), revision);
  EXPECT_EQ(dumpOf((*s)->history()), history);
}

TEST(SessionReload, ALongJournalWithoutSnapshotIsSnapshottedAtItsFirstLoad) {
  Dir dir;
  std::string id, history;
  {
    auto sessions = manager(dir.sub("store"), options(0, false));  // as a build without snapshots
    ASSERT_TRUE(sessions);
    auto s = sessions->create(test::gridObj(), "obj");
    ASSERT_TRUE(s);
    id = (*s)->id();
    for (size_t k = 0; k < 250; ++k) applyTo(**s, scriptEdit(k));
    history = dumpOf((*s)->history());
    ASSERT_FALSE(sessions->store().loadSession(id)->snapshot);
  }
  auto sessions = manager(dir.sub("store"), options(100, false));
  ASSERT_TRUE(sessions);
  auto s = sessions->get(id);
  ASSERT_TRUE(s) << s.status().toString();
  EXPECT_EQ(dumpOf((*s)->history()), history);
  sessions->flushSnapshots();
  auto rec = sessions->store().loadSession(id);
  ASSERT_TRUE(rec->snapshot);
  EXPECT_EQ(rec->snapshot->revision, (*s)->revision());
  EXPECT_TRUE(rec->journal.empty());
}

TEST(SessionReload, AnUnreadableSnapshotIsAClearErrorUnlessTheWholeJournalIsThere) {
  Dir dir;
  std::string id, history;
  uint64_t revision = 0;
  {
    auto sessions = manager(dir.sub("store"), options(0, false));
    ASSERT_TRUE(sessions);
    auto s = sessions->create(test::gridObj(), "obj");
    ASSERT_TRUE(s);
    id = (*s)->id();
    for (size_t k = 0; k < 120; ++k) applyTo(**s, scriptEdit(k));
    history = dumpOf((*s)->history());
    revision = (*s)->revision();
  }
  auto store = openSqliteStore(dir.sub("store"));
  ASSERT_TRUE(store);
  std::shared_ptr<SessionStore> shared = std::move(store).value();
  // A snapshot of another version, with the whole journal still stored: the journal is replayed.
  ASSERT_TRUE(shared->putSnapshot(id, revision - 10, R"({"v": 99})"));
  {
    SessionManager sessions(shared, options(0, false));
    auto s = sessions.get(id);
    ASSERT_TRUE(s) << s.status().toString();
    EXPECT_EQ(dumpOf((*s)->history()), history);
  }
  // Once the journal it covers is compacted, nothing can rebuild the session: a parse error that
  // says so, not a crash and not a wrong session.
  ASSERT_TRUE(shared->compactJournal(id, revision - 10));
  {
    SessionManager sessions(shared, options(0, false));
    auto s = sessions.get(id);
    ASSERT_FALSE(s);
    EXPECT_EQ(s.status().code(), StatusCode::kParseError);
    EXPECT_NE(s.status().message().find("snapshot"), std::string::npos) << s.status().message();
    EXPECT_NE(s.status().message().find("version 99"), std::string::npos) << s.status().message();
    EXPECT_NE(s.status().message().find("compacted"), std::string::npos) << s.status().message();
  }
}

}  // namespace
}  // namespace flexi::server
