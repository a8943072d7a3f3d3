// The server when its data directory fills up under it (issue 16, faults): a small tmpfs filled
// while it serves. Edits are refused with a clear problem (507 Insufficient Storage) over REST and
// over the WebSocket, /readyz turns unready, nothing acknowledged is lost or damaged (the session
// reads back at its last acknowledged revision, also after a restart), and the server recovers by
// itself when the space returns. And when the data directory turns read-only under it: an ext4 file
// system on a loop device, mounted errors=remount-ro, told to fail through its own sysfs switch
// (trigger_fs_error), which is what the kernel does to a disk that errs in production; an ordinary
// remount is refused while the store holds files open for writing. Edits are refused with 503, and
// after the operator's recovery (stop, fsck, mount, start) everything acknowledged is there.
//
// Mounting needs root with CAP_SYS_ADMIN (CI and tools/test.sh run as root), the read-only case
// also a free loop device and e2fsprogs: without them these tests skip, saying so.
#include <gtest/gtest.h>
#include <sys/mount.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <cstdio>
#include <fstream>

#include "tests/server/app/e2e_test_util.h"

namespace flexi::server::e2e {
namespace {

namespace fs = std::filesystem;

/// A tmpfs of `megabytes` mounted on a fresh directory, unmounted (lazily) by the destructor.
class Tmpfs {
 public:
  explicit Tmpfs(int megabytes) : root_("faults") {
    dir_ = root_.path() / "mnt";
    fs::create_directories(dir_);
    const std::string opts = "size=" + std::to_string(megabytes) + "m,mode=0755";
    if (::mount("tmpfs", dir_.c_str(), "tmpfs", 0, opts.c_str()) != 0) {
      error_ = std::string("cannot mount a tmpfs (needs root with CAP_SYS_ADMIN): ") + std::strerror(errno);
      return;
    }
    mounted_ = true;
  }
  ~Tmpfs() {
    if (mounted_) ::umount2(dir_.c_str(), MNT_DETACH);
  }
  const std::string& error() const { return error_; }
  const fs::path& dir() const { return dir_; }

  /// Writes zeros into `name` until the file system is full; the bytes written.
  std::uintmax_t fill(const std::string& name) {
    std::FILE* f = std::fopen((dir_ / name).c_str(), "wb");
    if (!f) return 0;
    std::setvbuf(f, nullptr, _IONBF, 0);
    const std::string chunk(64 * 1024, '\0');
    std::uintmax_t total = 0;
    for (;;) {
      const size_t n = std::fwrite(chunk.data(), 1, chunk.size(), f);
      total += n;
      if (n < chunk.size()) break;
    }
    std::fclose(f);
    return total;
  }

 private:
  TempDir root_;
  fs::path dir_;
  bool mounted_ = false;
  std::string error_;
};

/// The standard output of `command` (nullopt if it did not exit 0), without the trailing newline.
std::optional<std::string> commandOutput(const std::string& command) {
  std::FILE* p = ::popen(command.c_str(), "r");
  if (!p) return std::nullopt;
  std::string out;
  char buf[256];
  while (size_t n = std::fread(buf, 1, sizeof buf, p)) out.append(buf, n);
  if (::pclose(p) != 0) return std::nullopt;
  while (!out.empty() && (out.back() == '\n' || out.back() == '\r')) out.pop_back();
  return out;
}

/// An ext4 file system of `megabytes` in an image file, attached to a loop device and mounted with
/// errors=remount-ro on a fresh directory. `failDisk()` makes the kernel take it read-only the way
/// it does when a disk errs (every write, also to files already open, then fails with EROFS);
/// `repair()` is the operator's recovery: unmount, e2fsck, mount again.
class LoopExt4 {
 public:
  explicit LoopExt4(int megabytes) : root_("faults_ro") {
    image_ = root_.path() / "disk.img";
    dir_ = root_.path() / "mnt";
    fs::create_directories(dir_);
    if (::geteuid() != 0) {
      error_ = "mounting a loop device needs root";
      return;
    }
    if (!commandOutput("command -v mkfs.ext4 && command -v e2fsck && command -v losetup")) {
      error_ = "needs mkfs.ext4, e2fsck (e2fsprogs) and losetup (util-linux)";
      return;
    }
    { std::ofstream(image_, std::ios::binary); }
    fs::resize_file(image_, std::uintmax_t(megabytes) << 20);
    if (!commandOutput("mkfs.ext4 -q -F " + image_.string() + " 2>&1")) {
      error_ = "mkfs.ext4 failed on " + image_.string();
      return;
    }
    const auto dev = commandOutput("losetup --find --show " + image_.string() + " 2>/dev/null");
    if (!dev || dev->empty()) {
      error_ = "no free loop device (losetup --find failed)";
      return;
    }
    device_ = *dev;
    error_ = mount();
  }
  ~LoopExt4() {
    if (mounted_) ::umount2(dir_.c_str(), MNT_DETACH);
    if (!device_.empty()) commandOutput("losetup -d " + device_ + " 2>&1");
  }
  const std::string& error() const { return error_; }
  const fs::path& dir() const { return dir_; }

  /// The kernel's own "this file system has an error" (ext4's sysfs trigger_fs_error): with
  /// errors=remount-ro it aborts the journal and makes the mount read-only, open files or not.
  std::string failDisk() {
    const fs::path trigger = fs::path("/sys/fs/ext4") / fs::path(device_).filename() / "trigger_fs_error";
    std::ofstream(trigger) << "flexistickers storage fault test\n";
    std::FILE* f = std::fopen((dir_ / "probe").c_str(), "wb");
    if (f) {
      std::fclose(f);
      return "the file system is still writable after " + trigger.string();
    }
    if (errno != EROFS) return std::string("a probe write failed, but not with EROFS: ") + std::strerror(errno);
    return {};
  }

  /// Unmount (every file must be closed), repair with e2fsck, mount again. Empty, or what failed.
  std::string repair() {
    if (::umount2(dir_.c_str(), 0) != 0) return std::string("umount: ") + std::strerror(errno);
    mounted_ = false;
    // e2fsck exits 0 (clean) or 1 (errors corrected); 4 and up mean it could not repair.
    const int rc = std::system(("e2fsck -fy " + device_ + " >/dev/null 2>&1").c_str());
    if (!WIFEXITED(rc) || WEXITSTATUS(rc) > 1) return "e2fsck could not repair " + device_;
    return mount();
  }

 private:
  std::string mount() {
    if (::mount(device_.c_str(), dir_.c_str(), "ext4", 0, "errors=remount-ro") != 0)
      return std::string("cannot mount ") + device_ + ": " + std::strerror(errno);
    mounted_ = true;
    return {};
  }

  TempDir root_;
  fs::path image_, dir_;
  std::string device_;
  bool mounted_ = false;
  std::string error_;
};

HttpRes moveConstraint(std::uint16_t port, const RestSession& s, int k, double x) {
  return httpCall(port, http::verb::patch, "/v1/sessions/" + s.id + "/stickers/" + s.sticker + "/constraints/" +
                                               s.constraints[k % s.constraints.size()],
                  json{{"image", {x, 40.0 + k % 50}}}.dump());
}

std::uint64_t revisionOf(std::uint16_t port, const std::string& id) {
  const HttpRes res = httpCall(port, http::verb::get, "/v1/sessions/" + id);
  EXPECT_EQ(res.result_int(), 200u) << describe(res);
  return jsonBody(res).value("revision", std::uint64_t{0});
}

/// Over the WebSocket, a move of the session's first constraint (with `seq`) is answered with an
/// `error` of `status` carrying that seq, not an ack.
void expectWebSocketEditRefused(std::uint16_t port, const RestSession& s, int status, int seq) {
  SessionWs ws;
  ASSERT_FALSE(ws.connect(port, s.id));
  ASSERT_NE(ws.readOp("hello"), nullptr);
  ASSERT_FALSE(ws.send({{"op", "move_constraint"}, {"sticker", s.sticker}, {"constraint", s.constraints[0]},
                        {"image", {321.0, 42.0}}, {"seq", seq}}));
  const SessionWs::Msg* e = ws.readUntil([](const SessionWs::Msg& m) {
    return !m.binary && (m.j.value("op", "") == "error" || m.j.value("op", "") == "ack");
  });
  ASSERT_NE(e, nullptr);
  EXPECT_EQ(e->j["op"], "error") << e->j.dump();
  EXPECT_EQ(e->j["status"], status) << e->j.dump();
  EXPECT_EQ(e->j["seq"], seq);
}

/// Waits until GET /readyz answers `status` (at most 5 s).
bool readyzBecomes(std::uint16_t port, unsigned status) {
  const auto deadline = std::chrono::steady_clock::now() + 5s;
  while (std::chrono::steady_clock::now() < deadline) {
    if (httpCall(port, http::verb::get, "/readyz").result_int() == status) return true;
    std::this_thread::sleep_for(50ms);
  }
  return false;
}

TEST(StorageFaultsE2E, AFullDiskRefusesEditsWith507AndTheServerRecoversWhenSpaceReturns) {
  Tmpfs tmp(24);
  if (!tmp.error().empty()) GTEST_SKIP() << tmp.error();
  FixtureOptions fo;
  fo.data_dir = tmp.dir() / "data";
  RestSession s;
  std::uint64_t acked = 0;
  {
    ServerFixture server(fo);
    const std::uint16_t port = server.port();
    ASSERT_NO_FATAL_FAILURE(createRestSession(port, &s, 6));
    for (int k = 0; k < 5; ++k) ASSERT_EQ(moveConstraint(port, s, k, 100 + k).result_int(), 200u);
    acked = revisionOf(port, s.id);
    ASSERT_TRUE(readyzBecomes(port, 200));

    // The disk fills up. SQLite may still have room in pages it had (the WAL is reused after a
    // checkpoint), so edits go on until one is refused: every refusal is a 507 naming the full
    // storage, and every edit answered 200 is acknowledged.
    ASSERT_GT(tmp.fill("filler"), 0u);
    int refused = 0;
    for (int k = 0; k < 4000 && refused == 0; ++k) {
      const HttpRes res = moveConstraint(port, s, k, 200 + k % 100);
      if (res.result_int() == 200u) {
        acked = jsonBody(res)["revision"];
        continue;
      }
      ASSERT_TRUE(isProblem(res, 507, "full")) << "after " << k << " edits on a full disk";
      ++refused;
    }
    ASSERT_EQ(refused, 1) << "4000 edits on a full disk, and none was refused";
    // The WebSocket says the same, with the edit's seq; the connection stays usable.
    ASSERT_NO_FATAL_FAILURE(expectWebSocketEditRefused(port, s, 507, 7));
    // Unready, while reading still works: the session is at its last acknowledged revision.
    EXPECT_TRUE(readyzBecomes(port, 503)) << describe(httpCall(port, http::verb::get, "/readyz"));
    EXPECT_TRUE(isProblem(httpCall(port, http::verb::get, "/readyz"), 503, "storage"));
    EXPECT_EQ(revisionOf(port, s.id), acked);
    EXPECT_EQ(httpCall(port, http::verb::get, "/healthz").result_int(), 200u);  // alive all along

    // Space returns: ready again without a restart, and edits are acknowledged again.
    fs::remove(tmp.dir() / "filler");
    EXPECT_TRUE(readyzBecomes(port, 200)) << describe(httpCall(port, http::verb::get, "/readyz"));
    const HttpRes again = moveConstraint(port, s, 1, 123.0);
    ASSERT_EQ(again.result_int(), 200u) << describe(again);
    EXPECT_EQ(jsonBody(again)["revision"], acked + 1);
    acked += 1;
  }
  // Nothing acknowledged was lost or damaged: a new server on the same directory replays it all.
  ServerFixture restarted(fo);
  EXPECT_EQ(revisionOf(restarted.port(), s.id), acked);
  const HttpRes glb = httpCall(restarted.port(), http::verb::get, "/v1/sessions/" + s.id + "/model.glb");
  EXPECT_EQ(glb.result_int(), 200u) << "the stored assets read back";
}

TEST(StorageFaultsE2E, ADataDirectoryTurnedReadOnlyRefusesEditsWith503AndLosesNothingAcknowledged) {
  LoopExt4 disk(64);
  if (!disk.error().empty()) GTEST_SKIP() << disk.error();
  FixtureOptions fo;
  fo.data_dir = disk.dir() / "data";
  RestSession s;
  std::uint64_t acked = 0;
  {
    ServerFixture server(fo);
    const std::uint16_t port = server.port();
    ASSERT_NO_FATAL_FAILURE(createRestSession(port, &s, 6));
    for (int k = 0; k < 5; ++k) {
      const HttpRes res = moveConstraint(port, s, k, 100 + k);
      ASSERT_EQ(res.result_int(), 200u) << describe(res);
      acked = jsonBody(res)["revision"];
    }
    ASSERT_TRUE(readyzBecomes(port, 200));

    // The disk errs and the kernel takes the file system read-only under the running server.
    ASSERT_EQ(disk.failDisk(), "");
    const HttpRes refused = moveConstraint(port, s, 7, 250.0);
    EXPECT_TRUE(isProblem(refused, 503, "read-only")) << "an edit on a read-only data directory";
    EXPECT_FALSE(refused[http::field::retry_after].empty()) << "503 says when to retry";
    // A new session cannot be stored either, and says so.
    const HttpRes create = httpCall(port, http::verb::post, "/v1/sessions?format=obj",
                                    "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n");
    EXPECT_TRUE(isProblem(create, 503, "read-only")) << "a new session on a read-only data directory";
    // The WebSocket answers an edit with the same status and the edit's seq.
    ASSERT_NO_FATAL_FAILURE(expectWebSocketEditRefused(port, s, 503, 9));
    // Unready, alive, and what was acknowledged still reads back.
    EXPECT_TRUE(readyzBecomes(port, 503)) << describe(httpCall(port, http::verb::get, "/readyz"));
    EXPECT_TRUE(isProblem(httpCall(port, http::verb::get, "/readyz"), 503, "read-only"));
    EXPECT_EQ(httpCall(port, http::verb::get, "/healthz").result_int(), 200u);
    EXPECT_EQ(revisionOf(port, s.id), acked);
  }
  // The operator's recovery: with the server stopped, fsck and mount again. A new server on the
  // repaired directory has every acknowledged edit and the stored assets.
  ASSERT_EQ(disk.repair(), "");
  ServerFixture restarted(fo);
  EXPECT_EQ(revisionOf(restarted.port(), s.id), acked);
  const HttpRes glb = httpCall(restarted.port(), http::verb::get, "/v1/sessions/" + s.id + "/model.glb");
  EXPECT_EQ(glb.result_int(), 200u) << "the stored assets read back";
  const HttpRes again = moveConstraint(restarted.port(), s, 1, 123.0);
  ASSERT_EQ(again.result_int(), 200u) << describe(again);
  EXPECT_EQ(jsonBody(again)["revision"], acked + 1);
}

}  // namespace
}  // namespace flexi::server::e2e
