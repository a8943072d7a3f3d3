// "Acknowledged means durable" with snapshots and compaction (issue 16): a child process runs a
// SessionManager that snapshots every few revisions and edits a session through LiveSession::edit,
// reporting each acknowledged revision through a pipe; the parent SIGKILLs it -- at a random
// point, or while its snapshot thread is held just before a snapshot, between a snapshot and its
// compaction, or right after a compaction (the edits go on meanwhile) -- then reloads the session
// and checks that it holds every acknowledged edit and is exactly the history a twin that never
// crashed has at that revision.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <chrono>
#include <filesystem>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "server/app/session_manager.h"
#include "server/store/sqlite_store.h"
#include "tests/server/app/edit_script.h"
#include "tests/server/app/forwarding_store.h"

namespace flexi::server {
namespace {

using nlohmann::json;

constexpr uint64_t kHeld = UINT64_MAX;  // sent by the child once its snapshot thread is held

bool writeValue(int fd, uint64_t v) {
  // 8 bytes: one atomic pipe write, so the edit and snapshot threads' values never interleave.
  ssize_t w;
  do {
    w = ::write(fd, &v, sizeof(v));
  } while (w < 0 && errno == EINTR);
  return w == static_cast<ssize_t>(sizeof(v));
}

bool readValue(int fd, uint64_t* v) {
  char* p = reinterpret_cast<char*>(v);
  size_t got = 0;
  while (got < sizeof(*v)) {
    const ssize_t r = ::read(fd, p + got, sizeof(*v) - got);
    if (r < 0 && errno == EINTR) continue;
    if (r <= 0) return false;
    got += static_cast<size_t>(r);
  }
  return true;
}

enum class Hold { kNone, kBeforeSnapshot, kBeforeCompaction, kAfterCompaction };

// The child's store: the SQLite store, whose snapshot calls can hold the calling (snapshot) thread
// at one point, once, after telling the parent.
class HoldingSnapshots final : public test::ForwardingStore {
 public:
  HoldingSnapshots(std::unique_ptr<SessionStore> inner, Hold hold, int nth, int fd)
      : ForwardingStore(std::move(inner)), hold_(hold), nth_(nth), fd_(fd) {}
  Status putSnapshot(const std::string& id, std::uint64_t r, std::string_view s, const LeaseFence& f = {}) override {
    const bool hold = ++snapshots_ == nth_;
    if (hold && hold_ == Hold::kBeforeSnapshot) holdForever();
    return inner().putSnapshot(id, r, s, f);
  }
  Expected<std::uint64_t> compactJournal(const std::string& id, std::uint64_t through,
                                         const LeaseFence& f = {}) override {
    const bool hold = ++compactions_ == nth_;
    if (hold && hold_ == Hold::kBeforeCompaction) holdForever();
    auto n = inner().compactJournal(id, through, f);
    if (hold && hold_ == Hold::kAfterCompaction) holdForever();
    return n;
  }

 private:
  void holdForever() {
    writeValue(fd_, kHeld);
    for (;;) std::this_thread::sleep_for(std::chrono::seconds(1));  // until SIGKILL
  }
  const Hold hold_;
  const int nth_;
  const int fd_;
  std::atomic<int> snapshots_{0}, compactions_{0};
};

ManagerOptions options() {
  ManagerOptions o;
  o.texturing.atlas_size = 256;
  o.texturing.renderer.kind = render::RendererKind::kCpu;
  o.snapshot_every_revisions = 5;
  o.snapshot_tail_bytes = 0;
  o.snapshot_tail_fraction = 0;
  o.snapshot_on_unload = false;
  return o;
}

void checkReload(const std::filesystem::path& dir, const std::string& id, Hold hold,
                 const std::vector<uint64_t>& acked);

void crashAndReload(Hold hold, size_t kill_after) {
  const std::filesystem::path dir = std::filesystem::temp_directory_path() /
                                    ("flexi_snapcrash_" + std::to_string(::getpid()) + "_" +
                                     std::to_string(static_cast<int>(hold)));
  std::filesystem::remove_all(dir);
  std::string id;
  {
    auto store = openSqliteStore(dir.string());
    ASSERT_TRUE(store) << store.status().toString();
    SessionManager sessions(std::move(store).value(), options());
    auto s = sessions.create(test::gridObj(), "obj");
    ASSERT_TRUE(s) << s.status().toString();
    id = (*s)->id();
  }  // no thread of ours is left at the fork

  int fds[2];
  ASSERT_EQ(::pipe(fds), 0);
  const pid_t pid = ::fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {  // child: no gtest, no exit handlers
    ::close(fds[0]);
    auto store = openSqliteStore(dir.string());
    if (!store) ::_exit(2);
    auto holding = std::make_shared<HoldingSnapshots>(std::move(store).value(), hold, 3, fds[1]);
    SessionManager sessions(holding, options());
    auto s = sessions.get(id);
    if (!s) ::_exit(3);
    for (size_t k = 0;; ++k) {
      auto r = (*s)->edit(test::scriptEdit(k));
      if (r && !r->repeated && !writeValue(fds[1], r->revision)) ::_exit(4);  // acknowledged only now
    }
  }
  ::close(fds[1]);
  std::vector<uint64_t> acked;
  bool held = false;
  uint64_t v = 0;
  while ((hold == Hold::kNone ? acked.size() < kill_after : !held || acked.size() < kill_after) &&
         readValue(fds[0], &v)) {
    if (v == kHeld) {
      held = true;
    } else {
      acked.push_back(v);
    }
  }
  ::kill(pid, SIGKILL);
  while (readValue(fds[0], &v))
    if (v != kHeld) acked.push_back(v);
  ::close(fds[0]);
  int wstatus = 0;
  ::waitpid(pid, &wstatus, 0);
  ASSERT_TRUE(WIFSIGNALED(wstatus) && WTERMSIG(wstatus) == SIGKILL)
      << "the child ended on its own (exit code " << (WIFEXITED(wstatus) ? WEXITSTATUS(wstatus) : -1) << ")";
  ASSERT_EQ(held, hold != Hold::kNone) << "the snapshot thread was never held";
  ASSERT_FALSE(acked.empty());
  for (size_t i = 0; i < acked.size(); ++i) ASSERT_EQ(acked[i], i + 1) << "acknowledgements out of order";

  ASSERT_NO_FATAL_FAILURE(checkReload(dir, id, hold, acked));
  std::filesystem::remove_all(dir);
}

void checkReload(const std::filesystem::path& dir, const std::string& id, Hold hold,
                 const std::vector<uint64_t>& acked) {
  auto store = openSqliteStore(dir.string());
  ASSERT_TRUE(store) << store.status().toString();
  std::shared_ptr<SessionStore> shared = std::move(store).value();
  {
    auto rec = shared->loadSession(id);
    ASSERT_TRUE(rec) << rec.status().toString();
    ASSERT_TRUE(rec->snapshot) << "no snapshot was written before the kill";
    const uint64_t first = rec->journal.empty() ? rec->last_revision + 1 : rec->journal.front().revision;
    EXPECT_LE(first, rec->snapshot->revision + 1);
    if (hold == Hold::kBeforeCompaction) {
      EXPECT_LT(first, rec->snapshot->revision + 1) << "compacted after all?";
    }
  }
  ManagerOptions o = options();
  o.snapshot_every_revisions = 0;  // look, do not write
  SessionManager sessions(shared, o);
  auto s = sessions.get(id);
  ASSERT_TRUE(s) << s.status().toString();
  const uint64_t revision = (*s)->revision();
  EXPECT_GE(revision, acked.back()) << "an acknowledged edit was lost";
  EXPECT_LE(revision, acked.back() + 1) << "more than the edit in flight at the kill";
  // The twin that never crashed, taken to the same revision.
  EditHistory twin;
  for (size_t k = 0; twin.revision() < revision; ++k) {
    auto p = test::prepare(twin, test::scriptEdit(k), test::kGridMesh);
    if (p) twin.commit(std::move(p).value());
    ASSERT_LT(k, 100000u);
  }
  EXPECT_EQ(toSnapshotJson((*s)->history()).dump(), toSnapshotJson(twin).dump());
  // It goes on as the twin does.
  for (size_t k = 0; k < 5; ++k) {
    const json edit = {{"op", "undo"}};
    auto a = (*s)->edit(edit);
    auto b = test::prepare(twin, edit, test::kGridMesh);
    ASSERT_EQ(a.hasValue(), b.hasValue());
    if (b) {
      EXPECT_EQ(a->revision, twin.commit(std::move(b).value()).revision);
    }
  }
}

TEST(SessionSnapshotCrash, Kill9AtARandomPointLosesNoAcknowledgedEdit) {
  std::random_device rd;
  const unsigned seed = rd();
  SCOPED_TRACE("seed " + std::to_string(seed));
  std::mt19937 rng(seed);
  for (int round = 0; round < 2; ++round)
    ASSERT_NO_FATAL_FAILURE(crashAndReload(Hold::kNone, std::uniform_int_distribution<size_t>(20, 150)(rng)));
}

TEST(SessionSnapshotCrash, Kill9BeforeASnapshotIsWrittenLosesNoAcknowledgedEdit) {
  ASSERT_NO_FATAL_FAILURE(crashAndReload(Hold::kBeforeSnapshot, 25));
}

TEST(SessionSnapshotCrash, Kill9BetweenASnapshotAndItsCompactionLosesNoAcknowledgedEdit) {
  ASSERT_NO_FATAL_FAILURE(crashAndReload(Hold::kBeforeCompaction, 25));
}

TEST(SessionSnapshotCrash, Kill9RightAfterACompactionLosesNoAcknowledgedEdit) {
  ASSERT_NO_FATAL_FAILURE(crashAndReload(Hold::kAfterCompaction, 25));
}

}  // namespace
}  // namespace flexi::server
