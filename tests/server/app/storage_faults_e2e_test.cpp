// The server when its data directory fills up under it (issue 16, faults): a small tmpfs filled
// while it serves. Edits are refused with a clear problem (507 Insufficient Storage) over REST and
// over the WebSocket, /readyz turns unready, nothing acknowledged is lost or damaged (the session
// reads back at its last acknowledged revision, also after a restart), and the server recovers by
// itself when the space returns. (A data directory made read-only under the running server is
// mapped to 503 the same way, but cannot be staged here: Linux refuses to remount a file system
// read-only while the store holds files open for writing.)
//
// Mounting needs root with CAP_SYS_ADMIN (CI and tools/test.sh run as root): without it these tests
// skip, saying so.
#include <gtest/gtest.h>
#include <sys/mount.h>

#include <cerrno>
#include <cstring>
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
    SessionWs ws;
    ASSERT_FALSE(ws.connect(port, s.id));
    ASSERT_NE(ws.readOp("hello"), nullptr);
    ASSERT_FALSE(ws.send({{"op", "move_constraint"}, {"sticker", s.sticker}, {"constraint", s.constraints[0]},
                          {"image", {321.0, 42.0}}, {"seq", 7}}));
    const SessionWs::Msg* e = ws.readUntil([](const SessionWs::Msg& m) {
      return !m.binary && (m.j.value("op", "") == "error" || m.j.value("op", "") == "ack");
    });
    ASSERT_NE(e, nullptr);
    EXPECT_EQ(e->j["op"], "error") << e->j.dump();
    EXPECT_EQ(e->j["status"], 507) << e->j.dump();
    EXPECT_EQ(e->j["seq"], 7);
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

}  // namespace
}  // namespace flexi::server::e2e
