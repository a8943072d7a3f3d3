// The store's commit latency per edit (README "Scale-out"): SessionStore::append of one drag edit
// (the JSON the editor's move_constraint journals, ~130 bytes) under a lease fence, one after the
// other as one session's edits are, on each backend. The store's own durability: SQLite fsyncs its
// WAL (synchronous=FULL), PostgreSQL flushes its WAL at COMMIT (synchronous_commit=on); the figure
// is what every acknowledged edit waits for.
//
//   BM_Append/sqlite:     a data directory under $TMPDIR (default /tmp: the disk, not /dev/shm)
//   BM_Append/postgresql: the database FLEXI_TEST_POSTGRES names (skipped without):
//     bash tests/server/store/with_postgres.sh ./build/bench/session_store_append_bench
// Counters: p50_us, p99_us over the iterations (each one append, wall time).

#include <benchmark/benchmark.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "server/store/postgres_store.h"
#include "server/store/sqlite_store.h"

namespace flexi::server {
namespace {

std::string dragEdit(std::uint64_t k) {
  return R"({"op":"move_constraint","sticker":"s1","constraint":"c2","image":[)" + std::to_string(k % 997) +
         R"(.25,417.5],"request":"r)" + std::to_string(k) + R"("})";
}

void runAppends(benchmark::State& state, SessionStore& store) {
  const std::string id = "bench-" + std::to_string(::getpid());
  if (!store.createSession(id, "{}")) {
    state.SkipWithError("createSession failed");
    return;
  }
  auto lease = store.claimLease(id, "bench-node", std::chrono::minutes(10));
  if (!lease) {
    state.SkipWithError(lease.status().toString().c_str());
    return;
  }
  const LeaseFence fence{lease->owner, lease->epoch};
  std::uint64_t revision = 0;
  std::vector<double> us;
  for (auto _ : state) {
    const auto t0 = std::chrono::steady_clock::now();
    auto r = store.append(id, revision, dragEdit(revision), fence);
    const auto t1 = std::chrono::steady_clock::now();
    if (!r) {
      state.SkipWithError(r.status().toString().c_str());
      break;
    }
    revision = *r;
    us.push_back(std::chrono::duration<double, std::micro>(t1 - t0).count());
  }
  (void)store.deleteSession(id);
  if (us.empty()) return;
  std::sort(us.begin(), us.end());
  state.counters["p50_us"] = us[us.size() / 2];
  state.counters["p99_us"] = us[std::min(us.size() - 1, us.size() * 99 / 100)];
}

void BM_AppendSqlite(benchmark::State& state) {
  const char* tmp = std::getenv("TMPDIR");
  const std::filesystem::path dir =
      std::filesystem::path(tmp && *tmp ? tmp : "/tmp") / ("flexi_append_bench_" + std::to_string(::getpid()));
  {
    auto store = openSqliteStore(dir.string());
    if (!store) {
      state.SkipWithError(store.status().toString().c_str());
      return;
    }
    runAppends(state, **store);
  }
  std::filesystem::remove_all(dir);
}

void BM_AppendPostgres(benchmark::State& state) {
  const char* conninfo = std::getenv("FLEXI_TEST_POSTGRES");
  if (!conninfo || !*conninfo) {
    state.SkipWithError("FLEXI_TEST_POSTGRES is not set (run under tests/server/store/with_postgres.sh)");
    return;
  }
  auto store = openPostgresStore(conninfo);
  if (!store) {
    state.SkipWithError(store.status().toString().c_str());
    return;
  }
  runAppends(state, **store);
}

BENCHMARK(BM_AppendSqlite)->Name("BM_Append/sqlite")->Iterations(300)->Unit(benchmark::kMicrosecond)->UseRealTime();
BENCHMARK(BM_AppendPostgres)->Name("BM_Append/postgresql")->Iterations(300)->Unit(benchmark::kMicrosecond)->UseRealTime();

}  // namespace
}  // namespace flexi::server

BENCHMARK_MAIN();
