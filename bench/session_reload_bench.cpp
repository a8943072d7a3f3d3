// Bounded journals (issue 16): reloading a session that took 100K edits, with snapshots and
// compaction (the defaults: a snapshot every 1000 revisions) and without (the whole journal
// replayed), and what each leaves on disk.
//
// The session: the 10 x 10 grid mesh (so the engine's setup is negligible and the figure is the
// history's), one sticker with 19 constraints, then an hour of dragging as the editor sends it:
// gestures of 40 image-side moves (one undo step each), an undo and a redo after every fifth
// gesture, a request id on every edit (the client's resend protection; the session remembers the
// last 4096). 100K edits through LiveSession::edit, journaled in SQLite in a temporary directory
// (on /dev/shm when there is one: building the session is fsync-bound and not what is measured).
//
//   BM_Reload/1 (snapshots), BM_Reload/0 (journal): SessionManager::get() of the session in a fresh
//     manager: loadSession, restoring the snapshot (historyFromSnapshotJson), replaying the
//     tail, recording assets, the engine's setup for the grid. Counters: store_bytes (database
//     + WAL, at rest), journal_entries, snapshot_bytes; fresh_bytes is a fresh store holding one
//     session with the same snapshot and no journal (the size target: store_bytes <= 2 x that).
//   BM_RestoreSnapshot: historyFromSnapshotJson of that snapshot alone.
//   BM_WriteSnapshot: copying the history and serializing it (the snapshot thread's work).
//   BM_CopyHistory: the copy alone, the only part on the edit's path.
//
//   ninja -C build session_reload_bench && ./build/bench/session_reload_bench
//   (FLEXI_RELOAD_EDITS=N for another size.)

#include <benchmark/benchmark.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <memory>
#include <sstream>
#include <string>

#include "server/app/session_manager.h"
#include "server/store/sqlite_store.h"

namespace flexi::server {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

size_t editCount() {
  const char* env = std::getenv("FLEXI_RELOAD_EDITS");
  return env ? static_cast<size_t>(std::strtoull(env, nullptr, 10)) : 100'000;
}

std::string gridObj() {
  std::ostringstream obj;
  for (int y = 0; y < 10; ++y)
    for (int x = 0; x < 10; ++x) obj << "v " << x * 0.1 << ' ' << y * 0.1 << " 0\n";
  for (int y = 0; y < 9; ++y)
    for (int x = 0; x < 9; ++x) {
      const int i = y * 10 + x + 1;
      obj << "f " << i << ' ' << i + 1 << ' ' << i + 11 << "\nf " << i << ' ' << i + 11 << ' ' << i + 10 << '\n';
    }
  return obj.str();
}

// prefix + n, appended (`"c" + std::to_string(n)` trips GCC 12's false -Wrestrict positive).
std::string tag(const char* prefix, size_t n) {
  std::string s(prefix);
  s += std::to_string(n);
  return s;
}

// Edit k of the hour of dragging.
json dragHourEdit(size_t k) {
  const std::string request = tag("page1.", k);
  if (k == 0) return {{"op", "add_sticker"}, {"image", "photo"}, {"request", request}};
  if (k < 20)
    return {{"op", "add_constraint"},
            {"sticker", "s1"},
            {"mesh", {{"face", static_cast<int>(k * 7)}, {"bary", {0.2, 0.3, 0.5}}}},
            {"image", {k * 41.5, k * 23.25}},
            {"request", request}};
  const size_t j = k - 20, gesture = j / 42, step = j % 42;
  if (step == 40) return gesture % 5 == 4 ? json{{"op", "undo"}, {"request", request}} : json{};
  if (step == 41) return gesture % 5 == 4 ? json{{"op", "redo"}, {"request", request}} : json{};
  const std::string constraint = tag("c", 2 + gesture % 19);
  return {{"op", "move_constraint"},
          {"sticker", "s1"},
          {"constraint", constraint},
          {"image", {300.0 + step * 1.7 + gesture * 0.013, 200.0 + step * 0.9 - gesture * 0.007}},
          {"drag", tag("g", gesture)},
          {"request", request}};
}

std::uintmax_t storeBytes(const fs::path& dir) {
  std::error_code ec;
  const fs::path db = dir / kSqliteDatabaseFileName;
  std::uintmax_t bytes = fs::file_size(db, ec);
  if (ec) return 0;
  const std::uintmax_t wal = fs::file_size(fs::path(db.string() + "-wal"), ec);
  return ec ? bytes : bytes + wal;
}

ManagerOptions options(bool snapshots) {
  ManagerOptions o;
  o.texturing.atlas_size = 256;
  o.texturing.renderer.kind = render::RendererKind::kCpu;
  if (!snapshots) {
    o.snapshot_every_revisions = 0;
    o.snapshot_tail_bytes = 0;
    o.snapshot_tail_fraction = 0;
    o.snapshot_on_unload = false;
  }
  return o;
}

// One built session per variant, made once for the whole run.
struct Built {
  fs::path dir;
  std::string id;
  uint64_t revision = 0;
  std::uintmax_t store_bytes = 0, fresh_bytes = 0;
  size_t journal_entries = 0, snapshot_bytes = 0;
  std::string snapshot;
  double build_seconds = 0;
  std::string error;
};

fs::path scratch() {
  std::error_code ec;
  const fs::path shm = "/dev/shm";
  const fs::path base = fs::is_directory(shm, ec) ? shm : fs::temp_directory_path();
  return base / ("flexi_reload_bench_" + std::to_string(::getpid()));
}

Built build(bool snapshots) {
  Built b;
  auto fail = [&b](std::string why) {
    b.error = std::move(why);
    return b;
  };
  b.dir = scratch() / (snapshots ? "snapshots" : "journal");
  fs::remove_all(b.dir);
  const auto t0 = std::chrono::steady_clock::now();
  {
    auto store = openSqliteStore(b.dir.string());
    if (!store) return fail(store.status().toString());
    // Built as the server would run: with snapshot_on_unload off, the stop writes nothing more, so
    // what is measured is the periodic policy alone.
    ManagerOptions o = options(snapshots);
    o.snapshot_on_unload = false;
    SessionManager sessions(std::move(store).value(), o);
    auto s = sessions.create(gridObj(), "obj");
    if (!s) return fail(s.status().toString());
    b.id = (*s)->id();
    const size_t n = editCount();
    for (size_t k = 0; b.revision < n; ++k) {
      const json e = dragHourEdit(k);
      if (e.is_null()) continue;
      auto r = (*s)->edit(e);
      if (!r) return fail(tag("edit ", k) + ": " + r.status().toString());
      b.revision = r->revision;
      // Paced as a client is (at most --messages-per-second, 200): the snapshot thread is done
      // with one snapshot (~35 ms) long before the next is due. Unpaced, 12K edits/s outrun it
      // and the journal between snapshots grows by what arrives during each write.
      sessions.flushSnapshots();
    }
    sessions.flushSnapshots();
  }
  b.build_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  b.store_bytes = storeBytes(b.dir);
  Expected<SessionRecord> rec = [&]() -> Expected<SessionRecord> {
    FLEXI_ASSIGN_OR_RETURN(std::unique_ptr<SessionStore> store, openSqliteStore(b.dir.string()));
    return store->loadSession(b.id);
  }();
  if (!rec) return fail(rec.status().toString());
  b.journal_entries = rec->journal.size();
  if (rec->snapshot) b.snapshot = rec->snapshot->state_json;
  b.snapshot_bytes = b.snapshot.size();

  // The same snapshot in a fresh store, with no journal: what the session's state costs.
  if (!b.snapshot.empty()) {
    const fs::path fresh = scratch() / "fresh";
    fs::remove_all(fresh);
    {
      auto f = openSqliteStore(fresh.string());
      if (!f) return fail(f.status().toString());
      SessionStore& one = **f;
      if (!one.createSession(b.id, rec->meta_json) || !one.append(b.id, 0, "{}") ||
          !one.putSnapshot(b.id, 1, b.snapshot) || !one.compactJournal(b.id, 1))
        return fail("the fresh store failed");
    }
    b.fresh_bytes = storeBytes(fresh);
    fs::remove_all(fresh);
  }
  return b;
}

const Built& built(bool snapshots) {
  static const Built with = build(true);
  static const Built without = build(false);
  return snapshots ? with : without;
}

void BM_Reload(benchmark::State& state) {
  const bool snapshots = state.range(0) != 0;
  const Built& b = built(snapshots);
  if (!b.error.empty()) return state.SkipWithError(b.error.c_str());
  for (auto _ : state) {
    state.PauseTiming();
    auto store = openSqliteStore(b.dir.string());
    if (!store) return state.SkipWithError(store.status().toString().c_str());
    // A reader: no snapshot written at load or at the stop, so every iteration reloads the same.
    auto sessions = std::make_unique<SessionManager>(std::move(store).value(), options(false));
    state.ResumeTiming();
    auto s = sessions->get(b.id);
    if (!s) return state.SkipWithError(s.status().toString().c_str());
    if ((*s)->revision() != b.revision) return state.SkipWithError("reloaded at another revision");
    state.PauseTiming();
    s = notFound("released");
    sessions.reset();
    state.ResumeTiming();
  }
  state.counters["edits"] = static_cast<double>(b.revision);
  state.counters["store_bytes"] = static_cast<double>(b.store_bytes);
  state.counters["journal_entries"] = static_cast<double>(b.journal_entries);
  state.counters["snapshot_bytes"] = static_cast<double>(b.snapshot_bytes);
  state.counters["fresh_bytes"] = static_cast<double>(b.fresh_bytes);
  state.counters["build_s"] = b.build_seconds;
  state.SetLabel(snapshots ? "snapshots" : "journal");
}

void BM_RestoreSnapshot(benchmark::State& state) {
  const Built& b = built(true);
  if (!b.error.empty()) return state.SkipWithError(b.error.c_str());
  if (b.snapshot.empty()) return state.SkipWithError("no snapshot was written");
  for (auto _ : state) {
    auto h = historyFromSnapshotJson(b.snapshot);
    if (!h) return state.SkipWithError(h.status().toString().c_str());
    benchmark::DoNotOptimize(h->revision());
  }
  state.counters["snapshot_bytes"] = static_cast<double>(b.snapshot.size());
}

void BM_WriteSnapshot(benchmark::State& state) {
  const Built& b = built(true);
  if (!b.error.empty()) return state.SkipWithError(b.error.c_str());
  auto h = historyFromSnapshotJson(b.snapshot);
  if (!h) return state.SkipWithError(h.status().toString().c_str());
  for (auto _ : state) {
    const EditHistory copy = *h;  // what the edit's thread does, under the session's lock
    benchmark::DoNotOptimize(copy.revision());
    std::string text = toSnapshotJson(copy).dump();  // what the snapshot thread does
    benchmark::DoNotOptimize(text.data());
  }
}

void BM_CopyHistory(benchmark::State& state) {
  const Built& b = built(true);
  if (!b.error.empty()) return state.SkipWithError(b.error.c_str());
  auto h = historyFromSnapshotJson(b.snapshot);
  if (!h) return state.SkipWithError(h.status().toString().c_str());
  for (auto _ : state) {
    // The only snapshot work on the edit's path: the copy the snapshot thread serializes.
    auto copy = std::make_shared<const EditHistory>(*h);
    benchmark::DoNotOptimize(copy.get());
  }
}

BENCHMARK(BM_Reload)->Arg(1)->Arg(0)->Iterations(3)->Repetitions(5)->ReportAggregatesOnly(true)->Unit(
    benchmark::kMillisecond);
BENCHMARK(BM_RestoreSnapshot)->Repetitions(5)->ReportAggregatesOnly(true)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_WriteSnapshot)->Repetitions(5)->ReportAggregatesOnly(true)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_CopyHistory)->Repetitions(5)->ReportAggregatesOnly(true)->Unit(benchmark::kMicrosecond);

}  // namespace
}  // namespace flexi::server

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  std::error_code ec;
  std::filesystem::remove_all(flexi::server::scratch(), ec);
  return 0;
}
