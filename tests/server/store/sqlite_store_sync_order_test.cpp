// "Acknowledged means durable" down to the syscalls. The kill -9 tests (sqlite_store_crash_test)
// kill only the writer process: the kernel's page cache survives it, so they would pass with
// synchronous=OFF. These tests record, in one order, what reaches the disk while the store works:
//   - SQLite's writes and syncs of the WAL and the database file, through a VFS that wraps the
//     default one (registered as the default inside this process, so the store's sqlite3_open_v2
//     uses it without knowing);
//   - the store's own fsync(2) and rename(2) calls for asset files, through definitions of those
//     two functions in this test executable (they forward to libc's; the store's calls link to
//     them), recording only while a test asks for it;
// and check that every append and every new asset was on disk, in the right order, before the
// call returned OK. A control shows the recorder tells the difference: a WAL commit under
// synchronous=NORMAL returns without syncing the WAL.

#include <dlfcn.h>
#include <gtest/gtest.h>
#include <limits.h>
#include <sqlite3.h>
#include <unistd.h>

#include <atomic>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <mutex>
#include <string>
#include <vector>

#include "server/store/sha256.h"
#include "server/store/sqlite_store.h"
#include "tests/server/store/store_test_util.h"

namespace flexi::server {
namespace {

using testing::cat;
using testing::TempDir;

// ---- The recorder --------------------------------------------------------------------------------

enum class Op { kWalWrite, kWalSync, kDbWrite, kDbSync, kFsync, kRename, kBegin, kEnd };

const char* toString(Op op) {
  switch (op) {
    case Op::kWalWrite:
      return "WAL write";
    case Op::kWalSync:
      return "WAL sync";
    case Op::kDbWrite:
      return "db write";
    case Op::kDbSync:
      return "db sync";
    case Op::kFsync:
      return "fsync";
    case Op::kRename:
      return "rename";
    case Op::kBegin:
      return "call begins";
    case Op::kEnd:
      return "call returned OK";
  }
  return "?";
}

struct Event {
  Op op;
  std::string path, to;  // fsync: the file's path; rename: from and to
};

std::atomic<bool> g_recording{false};
std::mutex g_log_mu;
std::vector<Event> g_log;

void record(Op op, std::string path = {}, std::string to = {}) {
  if (!g_recording.load()) return;
  std::lock_guard lock(g_log_mu);
  g_log.push_back({op, std::move(path), std::move(to)});
}

/// Records while alive; the log starts empty.
class Recording {
 public:
  Recording() {
    std::lock_guard lock(g_log_mu);
    g_log.clear();
    g_recording = true;
  }
  ~Recording() { g_recording = false; }
  std::vector<Event> log() const {
    std::lock_guard lock(g_log_mu);
    return g_log;
  }
};

std::string dump(const std::vector<Event>& log, size_t from, size_t to) {
  std::string s;
  for (size_t k = from; k < to && k < log.size(); ++k)
    s += cat({"\n  ", std::to_string(k), " ", toString(log[k].op), " ", log[k].path, log[k].to.empty() ? "" : " -> ",
              log[k].to});
  return s;
}

// ---- A VFS that records the WAL's and the database's writes and syncs -------------------------------

sqlite3_vfs* g_real_vfs = nullptr;  // the default VFS the probe wraps ("unix")

struct ProbeFile {
  sqlite3_file base;
  sqlite3_file* real;  // the wrapped VFS's file, right after this struct in the same allocation
  bool wal;            // opened as a WAL (SQLITE_OPEN_WAL), else the database or another file
  bool main_db;
};
sqlite3_file* real(sqlite3_file* f) { return reinterpret_cast<ProbeFile*>(f)->real; }

int fClose(sqlite3_file* f) { return real(f)->pMethods->xClose(real(f)); }
int fRead(sqlite3_file* f, void* p, int n, sqlite3_int64 off) { return real(f)->pMethods->xRead(real(f), p, n, off); }
int fWrite(sqlite3_file* f, const void* p, int n, sqlite3_int64 off) {
  const ProbeFile* pf = reinterpret_cast<ProbeFile*>(f);
  if (pf->wal) record(Op::kWalWrite);
  if (pf->main_db) record(Op::kDbWrite);
  return real(f)->pMethods->xWrite(real(f), p, n, off);
}
int fTruncate(sqlite3_file* f, sqlite3_int64 size) { return real(f)->pMethods->xTruncate(real(f), size); }
int fSync(sqlite3_file* f, int flags) {
  const int rc = real(f)->pMethods->xSync(real(f), flags);
  const ProbeFile* pf = reinterpret_cast<ProbeFile*>(f);
  if (rc == SQLITE_OK && pf->wal) record(Op::kWalSync);  // after it completed
  if (rc == SQLITE_OK && pf->main_db) record(Op::kDbSync);
  return rc;
}
int fFileSize(sqlite3_file* f, sqlite3_int64* size) { return real(f)->pMethods->xFileSize(real(f), size); }
int fLock(sqlite3_file* f, int level) { return real(f)->pMethods->xLock(real(f), level); }
int fUnlock(sqlite3_file* f, int level) { return real(f)->pMethods->xUnlock(real(f), level); }
int fCheckReservedLock(sqlite3_file* f, int* out) { return real(f)->pMethods->xCheckReservedLock(real(f), out); }
int fFileControl(sqlite3_file* f, int op, void* arg) { return real(f)->pMethods->xFileControl(real(f), op, arg); }
int fSectorSize(sqlite3_file* f) { return real(f)->pMethods->xSectorSize(real(f)); }
int fDeviceCharacteristics(sqlite3_file* f) { return real(f)->pMethods->xDeviceCharacteristics(real(f)); }
int fShmMap(sqlite3_file* f, int page, int size, int extend, void volatile** out) {
  return real(f)->pMethods->xShmMap(real(f), page, size, extend, out);
}
int fShmLock(sqlite3_file* f, int offset, int n, int flags) {
  return real(f)->pMethods->xShmLock(real(f), offset, n, flags);
}
void fShmBarrier(sqlite3_file* f) { real(f)->pMethods->xShmBarrier(real(f)); }
int fShmUnmap(sqlite3_file* f, int remove) { return real(f)->pMethods->xShmUnmap(real(f), remove); }
int fFetch(sqlite3_file* f, sqlite3_int64 off, int n, void** out) {
  return real(f)->pMethods->xFetch(real(f), off, n, out);
}
int fUnfetch(sqlite3_file* f, sqlite3_int64 off, void* p) { return real(f)->pMethods->xUnfetch(real(f), off, p); }

const sqlite3_io_methods kProbeMethods = {3,
                                          fClose,
                                          fRead,
                                          fWrite,
                                          fTruncate,
                                          fSync,
                                          fFileSize,
                                          fLock,
                                          fUnlock,
                                          fCheckReservedLock,
                                          fFileControl,
                                          fSectorSize,
                                          fDeviceCharacteristics,
                                          fShmMap,
                                          fShmLock,
                                          fShmBarrier,
                                          fShmUnmap,
                                          fFetch,
                                          fUnfetch};

int vOpen(sqlite3_vfs*, const char* name, sqlite3_file* f, int flags, int* out_flags) {
  ProbeFile* p = reinterpret_cast<ProbeFile*>(f);
  p->real = reinterpret_cast<sqlite3_file*>(p + 1);
  std::memset(p->real, 0, static_cast<size_t>(g_real_vfs->szOsFile));
  p->wal = (flags & SQLITE_OPEN_WAL) != 0;
  p->main_db = (flags & SQLITE_OPEN_MAIN_DB) != 0;
  const int rc = g_real_vfs->xOpen(g_real_vfs, name, p->real, flags, out_flags);
  // xClose is called whenever pMethods is set, also after a failed xOpen: follow the real file.
  p->base.pMethods = p->real->pMethods != nullptr ? &kProbeMethods : nullptr;
  return rc;
}
int vDelete(sqlite3_vfs*, const char* name, int sync_dir) { return g_real_vfs->xDelete(g_real_vfs, name, sync_dir); }
int vAccess(sqlite3_vfs*, const char* name, int flags, int* out) {
  return g_real_vfs->xAccess(g_real_vfs, name, flags, out);
}
int vFullPathname(sqlite3_vfs*, const char* name, int n, char* out) {
  return g_real_vfs->xFullPathname(g_real_vfs, name, n, out);
}
void* vDlOpen(sqlite3_vfs*, const char* name) { return g_real_vfs->xDlOpen(g_real_vfs, name); }
void vDlError(sqlite3_vfs*, int n, char* out) { g_real_vfs->xDlError(g_real_vfs, n, out); }
void (*vDlSym(sqlite3_vfs*, void* h, const char* sym))(void) { return g_real_vfs->xDlSym(g_real_vfs, h, sym); }
void vDlClose(sqlite3_vfs*, void* h) { g_real_vfs->xDlClose(g_real_vfs, h); }
int vRandomness(sqlite3_vfs*, int n, char* out) { return g_real_vfs->xRandomness(g_real_vfs, n, out); }
int vSleep(sqlite3_vfs*, int us) { return g_real_vfs->xSleep(g_real_vfs, us); }
int vCurrentTime(sqlite3_vfs*, double* out) { return g_real_vfs->xCurrentTime(g_real_vfs, out); }
int vGetLastError(sqlite3_vfs*, int n, char* out) { return g_real_vfs->xGetLastError(g_real_vfs, n, out); }
int vCurrentTimeInt64(sqlite3_vfs*, sqlite3_int64* out) { return g_real_vfs->xCurrentTimeInt64(g_real_vfs, out); }

/// Registers the probe as the default VFS while alive; the previous default comes back after.
class ProbeVfs {
 public:
  ProbeVfs() {
    g_real_vfs = sqlite3_vfs_find(nullptr);
    EXPECT_NE(g_real_vfs, nullptr);
    EXPECT_GE(g_real_vfs->iVersion, 2);
    vfs_.iVersion = 2;
    vfs_.szOsFile = static_cast<int>(sizeof(ProbeFile)) + g_real_vfs->szOsFile;
    vfs_.mxPathname = g_real_vfs->mxPathname;
    vfs_.zName = "flexi_sync_probe";
    vfs_.xOpen = vOpen;
    vfs_.xDelete = vDelete;
    vfs_.xAccess = vAccess;
    vfs_.xFullPathname = vFullPathname;
    vfs_.xDlOpen = vDlOpen;
    vfs_.xDlError = vDlError;
    vfs_.xDlSym = vDlSym;
    vfs_.xDlClose = vDlClose;
    vfs_.xRandomness = vRandomness;
    vfs_.xSleep = vSleep;
    vfs_.xCurrentTime = vCurrentTime;
    vfs_.xGetLastError = vGetLastError;
    vfs_.xCurrentTimeInt64 = vCurrentTimeInt64;
    EXPECT_EQ(sqlite3_vfs_register(&vfs_, /*makeDflt=*/1), SQLITE_OK);
    EXPECT_EQ(sqlite3_vfs_find(nullptr), &vfs_);
  }
  ~ProbeVfs() {
    sqlite3_vfs_unregister(&vfs_);
    sqlite3_vfs_register(g_real_vfs, /*makeDflt=*/1);
  }
  ProbeVfs(const ProbeVfs&) = delete;
  ProbeVfs& operator=(const ProbeVfs&) = delete;

 private:
  sqlite3_vfs vfs_{};
};

std::string pathOfFd(int fd) {
  char link[64], target[PATH_MAX];
  std::snprintf(link, sizeof link, "/proc/self/fd/%d", fd);
  const ssize_t n = ::readlink(link, target, sizeof target - 1);
  return n > 0 ? std::string(target, static_cast<size_t>(n)) : std::string("fd ") + std::to_string(fd);
}

}  // namespace
}  // namespace flexi::server

// ---- fsync(2) and rename(2) of this executable: libc's, recorded while a test records ------------
// The store's calls to them (server/store/sqlite_store.cpp, linked into this executable) bind to
// these definitions; everything else that calls them gets libc's behaviour unchanged.
extern "C" int fsync(int fd) {
  using Fn = int (*)(int);
  static const Fn libc = reinterpret_cast<Fn>(::dlsym(RTLD_NEXT, "fsync"));
  const int rc = libc(fd);
  if (rc == 0 && flexi::server::g_recording.load())
    flexi::server::record(flexi::server::Op::kFsync, flexi::server::pathOfFd(fd));
  return rc;
}
extern "C" int rename(const char* from, const char* to) noexcept {
  using Fn = int (*)(const char*, const char*);
  static const Fn libc = reinterpret_cast<Fn>(::dlsym(RTLD_NEXT, "rename"));
  const int rc = libc(from, to);
  if (rc == 0 && flexi::server::g_recording.load()) flexi::server::record(flexi::server::Op::kRename, from, to);
  return rc;
}

namespace flexi::server {
namespace {

namespace fs = std::filesystem;

// The first event at or after `from` and before `end` for which `pred` holds, else `end`.
template <typename Pred>
size_t find(const std::vector<Event>& log, size_t from, size_t end, Pred pred) {
  for (size_t k = from; k < end; ++k)
    if (pred(log[k])) return k;
  return end;
}
// The last such event, else `end`.
template <typename Pred>
size_t findLast(const std::vector<Event>& log, size_t from, size_t end, Pred pred) {
  size_t found = end;
  for (size_t k = from; k < end; ++k)
    if (pred(log[k])) found = k;
  return found;
}
auto is(Op op) {
  return [op](const Event& e) { return e.op == op; };
}

/// Each [kBegin, kEnd] window of the log: the commit's WAL writes, then a WAL sync, before kEnd.
::testing::AssertionResult eachCallSyncedItsWalWritesBeforeReturning(const std::vector<Event>& log) {
  size_t windows = 0;
  for (size_t begin = find(log, 0, log.size(), is(Op::kBegin)); begin < log.size();
       begin = find(log, begin + 1, log.size(), is(Op::kBegin))) {
    const size_t end = find(log, begin, log.size(), is(Op::kEnd));
    if (end == log.size()) return ::testing::AssertionFailure() << "a call without its end" << dump(log, begin, end);
    ++windows;
    const size_t last_write = findLast(log, begin, end, is(Op::kWalWrite));
    if (last_write == end)
      return ::testing::AssertionFailure()
             << "call " << windows << " wrote nothing to the WAL" << dump(log, begin, end + 1);
    if (find(log, last_write, end, is(Op::kWalSync)) == end)
      return ::testing::AssertionFailure()
             << "call " << windows << " returned before its WAL writes were synced" << dump(log, begin, end + 1);
  }
  if (windows == 0) return ::testing::AssertionFailure() << "no call was recorded";
  return ::testing::AssertionSuccess();
}

TEST(SqliteStoreSyncOrder, EveryAcknowledgedAppendWasSyncedToTheWalBeforeItReturned) {
  TempDir dir;
  ProbeVfs probe;
  {
    auto store = openSqliteStore(dir.str());
    ASSERT_TRUE(store) << store.status().toString();
    ASSERT_TRUE((*store)->createSession("s", "{}"));
    const Recording rec;
    for (std::uint64_t r = 0; r < 20; ++r) {
      record(Op::kBegin);
      Expected<std::uint64_t> rev =
          (*store)->append("s", r, cat({R"({"op":"move","rev":)", std::to_string(r + 1), "}"}));
      ASSERT_TRUE(rev) << rev.status().toString();
      ASSERT_EQ(*rev, r + 1);
      record(Op::kEnd);  // here the server would acknowledge the edit
    }
    EXPECT_TRUE(eachCallSyncedItsWalWritesBeforeReturning(rec.log()));
  }
}

TEST(SqliteStoreSyncOrder, ANewAssetIsSyncedFileThenNameThenRowBeforePutAssetReturns) {
  TempDir dir;
  ProbeVfs probe;
  auto store = openSqliteStore(dir.str());
  ASSERT_TRUE(store) << store.status().toString();
  const std::string bytes(100 * 1024, 'a');
  const std::string id = sha256Hex(bytes);
  const Recording rec;
  record(Op::kBegin);
  Expected<std::string> put = (*store)->putAsset(bytes, "application/octet-stream");
  ASSERT_TRUE(put) << put.status().toString();
  record(Op::kEnd);
  ASSERT_EQ(*put, id);
  const std::vector<Event> log = rec.log();
  const size_t end = find(log, 0, log.size(), is(Op::kEnd));
  ASSERT_LT(end, log.size());
  // The file is renamed into place under its id...
  const size_t renamed =
      find(log, 0, end, [&](const Event& e) { return e.op == Op::kRename && fs::path(e.to).filename() == id; });
  ASSERT_LT(renamed, end) << "no rename onto the asset's name" << dump(log, 0, end + 1);
  const fs::path tmp = log[renamed].path, dir_path = fs::path(log[renamed].to).parent_path();
  // ...after its own fsync (the temp file), and the directory is synced after it (the name).
  EXPECT_LT(find(log, 0, renamed, [&](const Event& e) { return e.op == Op::kFsync && fs::path(e.path) == tmp; }),
            renamed)
      << "the file was renamed into place before it was synced" << dump(log, 0, end + 1);
  const size_t dir_synced =
      find(log, renamed, end, [&](const Event& e) { return e.op == Op::kFsync && fs::path(e.path) == dir_path; });
  ASSERT_LT(dir_synced, end) << "the directory was not synced after the rename" << dump(log, 0, end + 1);
  // Then the row: its commit's WAL writes are synced before putAsset returns.
  const size_t row_written = find(log, dir_synced, end, is(Op::kWalWrite));
  EXPECT_LT(row_written, end) << "no row written after the file was in place" << dump(log, 0, end + 1);
  EXPECT_EQ(find(log, 0, dir_synced, is(Op::kWalWrite)), dir_synced)
      << "the row was written before the file was durable" << dump(log, 0, end + 1);
  EXPECT_TRUE(eachCallSyncedItsWalWritesBeforeReturning(log));
}

// The control: the recorder tells a durable commit from one that is not. Under
// synchronous=NORMAL, SQLite's WAL mode syncs at checkpoints only, so a commit returns with its
// WAL writes unsynced, and the check above fails on it.
TEST(SqliteStoreSyncOrder, TheRecorderSeesAWalCommitWithoutSync) {
  TempDir dir;
  ProbeVfs probe;
  sqlite3* db = nullptr;
  ASSERT_EQ(
      sqlite3_open_v2((dir.path() / "control.db").c_str(), &db, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE, nullptr),
      SQLITE_OK);
  auto exec = [&](const char* sql) { return sqlite3_exec(db, sql, nullptr, nullptr, nullptr); };
  ASSERT_EQ(exec("PRAGMA journal_mode = WAL; CREATE TABLE t(x)"), SQLITE_OK);
  for (const char* sync : {"PRAGMA synchronous = NORMAL", "PRAGMA synchronous = FULL"}) {
    SCOPED_TRACE(sync);
    ASSERT_EQ(exec(sync), SQLITE_OK);
    const Recording rec;
    record(Op::kBegin);
    ASSERT_EQ(exec("INSERT INTO t VALUES (1)"), SQLITE_OK);
    record(Op::kEnd);
    EXPECT_EQ(static_cast<bool>(eachCallSyncedItsWalWritesBeforeReturning(rec.log())),
              std::strcmp(sync, "PRAGMA synchronous = FULL") == 0)
        << dump(rec.log(), 0, rec.log().size());
  }
  sqlite3_close(db);
}

}  // namespace
}  // namespace flexi::server
