#pragma once
// Helpers for the server's end-to-end tests (tests/server/app/*_e2e_test.cpp): an in-process
// server on 127.0.0.1 (SQLite store in a fresh temp dir, the real Api and transport on an
// ephemeral port), the test scene as an OBJ upload and a PNG photo, HTTP calls with headers,
// GLB chunks, external tools run with a time limit, and a child process with a stderr pipe.
// Every network operation has a deadline (tests/server/transport/test_clients.h), so a broken
// server fails a test instead of hanging it.

#include <fcntl.h>
#include <gtest/gtest.h>
#include <poll.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <deque>
#include <filesystem>
#include <fstream>
#include <functional>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <sstream>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "core/image/image_convert.h"
#include "core/image/image_io.h"
#include "core/io/mesh_reader.h"
#include "core/io/obj_writer.h"
#include "core/synthetic/photo_render.h"
#include "core/synthetic/photo_scene.h"
#include "core/synthetic/procedural_texture.h"
#include "server/app/api.h"
#include "server/app/session_manager.h"
#include "server/store/sqlite_store.h"
#include "server/transport/server.h"
#include "tests/core/export/export_test_util.h"
#include "tests/server/transport/test_clients.h"

namespace flexi::server::e2e {

using nlohmann::json;
using namespace std::chrono_literals;
namespace http = boost::beast::http;
using HttpRes = http::response<http::string_body>;

/// A fresh, empty directory (mkdtemp under the temp directory); removed with its contents by the
/// destructor unless FLEXI_KEEP_TEST_FILES is set.
class TempDir {
 public:
  explicit TempDir(const std::string& name) {
    std::string pattern = (std::filesystem::temp_directory_path() / ("flexi_e2e_" + name + "_XXXXXX")).string();
    if (::mkdtemp(pattern.data()) == nullptr) throw std::runtime_error("mkdtemp failed for " + pattern);
    path_ = pattern;
  }
  ~TempDir() {
    if (std::getenv("FLEXI_KEEP_TEST_FILES") != nullptr) return;
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  const std::filesystem::path& path() const { return path_; }

 private:
  std::filesystem::path path_;
};

// File and shell helpers shared with the export tests.
inline std::string readFile(const std::filesystem::path& path) { return flexi::test::readBytes(path); }
inline void writeFile(const std::filesystem::path& path, std::string_view bytes) {
  flexi::test::writeBytes(path, bytes.data(), bytes.size());
}
using flexi::test::shellQuote;

/// Runs `command` through the shell under coreutils `timeout` (SIGTERM after `seconds`, SIGKILL 2 s
/// later), stdout and stderr together into `output`; returns the exit status (124: timed out).
inline int runCommand(const std::string& command, std::string* output, int seconds = 15) {
  const std::string full = "timeout -k 2 " + std::to_string(seconds) + " " + command + " 2>&1";
  FILE* pipe = ::popen(full.c_str(), "r");
  if (pipe == nullptr) return -1;
  char buf[4096];
  size_t n;
  while ((n = std::fread(buf, 1, sizeof buf, pipe)) > 0)
    if (output) output->append(buf, n);
  const int status = ::pclose(pipe);
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + (WIFSIGNALED(status) ? WTERMSIG(status) : 0);
}

// ---------------------------------------------------------------------------------------------
// The scene: a 48 x 24 cylinder (2304 faces) as OBJ bytes, a half-size photo of it as PNG, and
// its 12 vertex constraints with the image positions halved to match the photo.

struct SceneData {
  PhotoScene scene;
  std::string obj;    // what a client uploads to create a session
  std::string photo;  // PNG, scene size / 2
};

inline const SceneData& sceneData() {
  static const SceneData* data = [] {
    auto* d = new SceneData;
    PhotoSceneOptions o;
    o.segments = 48;
    o.stacks = 24;
    d->scene = makePhotoScene(o);
    const TempDir dir("scene");
    const std::filesystem::path obj = dir.path() / "scene.obj";
    if (!writeObj(d->scene.model, obj.string())) std::abort();
    d->obj = readFile(obj);
    const MipPyramid texture = MipPyramid::build(makeProceduralTexture({.width = 256, .height = 128}));
    auto photo = SyntheticPhoto::render(d->scene.object, d->scene.model.uvs, d->scene.model.face_uvs, texture,
                                        d->scene.camera, {d->scene.image_width / 2, d->scene.image_height / 2, 1});
    if (!photo) std::abort();
    auto png = encodeImage(toImage8(photo->image()));
    if (!png) std::abort();
    d->photo.assign(png->begin(), png->end());
    return d;
  }();
  return *data;
}

/// The body of POST .../constraints for the scene's k-th constraint.
inline json constraintBody(int k) {
  const Constraint& c = sceneData().scene.constraints.at(static_cast<size_t>(k));
  return {{"mesh", {{"vertex", c.mesh.vertex}}}, {"image", {c.image.x() / 2, c.image.y() / 2}}};
}

// ---------------------------------------------------------------------------------------------
// The in-process server.

struct FixtureOptions {
  std::string bearer_token;
  std::uint64_t max_body_bytes = 4ull * 1024 * 1024;
  std::chrono::milliseconds body_timeout{1000};
  std::string demo_session;  // ApiOptions::demo_session
  std::filesystem::path data_dir;  // the store's directory; empty = "data" in the fixture's temp dir
  // Last word on the options (limits of the hardening tests), applied after the defaults above.
  std::function<void(ServerOptions&)> server;
  std::function<void(ManagerOptions&)> manager;
};

/// SessionManager on a SQLite store in a fresh temp dir, the Api and the transport on
/// 127.0.0.1:0; atlas 256², CPU renderer. Stopped and removed by the destructor (server first).
class ServerFixture {
 public:
  explicit ServerFixture(const FixtureOptions& fo = {}) : dir_("server") {
    auto store = openSqliteStore((fo.data_dir.empty() ? dir_.path() / "data" : fo.data_dir).string());
    if (!store) throw std::runtime_error("store: " + store.status().toString());
    store_ = std::shared_ptr<SessionStore>(std::move(store).value());
    ManagerOptions mo;
    mo.texturing.atlas_size = 256;
    mo.texturing.renderer.kind = render::RendererKind::kCpu;
    if (fo.manager) fo.manager(mo);
    manager_ = std::make_unique<SessionManager>(store_, mo);
    ApiOptions ao;
    ao.bearer_token = fo.bearer_token;
    ao.demo_session = fo.demo_session;
    ao.openapi_path = openapiPath().string();
    api_ = std::make_unique<Api>(*manager_, ao);
    ServerOptions so;
    so.host = "127.0.0.1";
    so.port = 0;
    so.worker_threads = 4;
    so.max_body_bytes = fo.max_body_bytes;
    so.header_timeout = 5000ms;
    so.body_timeout = fo.body_timeout;
    so.linger_timeout = 500ms;
    so.drain_timeout = 3000ms;
    so.ws_close_timeout = 2000ms;
    if (fo.server) fo.server(so);
    Api* api = api_.get();
    server_ = std::make_unique<Server>(
        so, [api](Request r) { return api->handle(std::move(r)); }, api_->webSocketHandler());
    if (Status st = server_->start(); !st) throw std::runtime_error("start: " + st.toString());
    Server* srv = server_.get();
    api_->setTransportMetrics([srv] { return srv->metrics(); });
  }
  ~ServerFixture() { server_->stop(); }

  std::uint16_t port() const { return server_->port(); }
  SessionManager& manager() { return *manager_; }
  SessionStore& store() { return *store_; }
  Server& server() { return *server_; }

  static std::filesystem::path openapiPath() {
    return std::filesystem::path(FLEXI_TEST_FIXTURES_DIR) / ".." / "protocol" / "openapi.json";
  }

 private:
  TempDir dir_;
  std::shared_ptr<SessionStore> store_;
  std::unique_ptr<SessionManager> manager_;
  std::unique_ptr<Api> api_;
  std::unique_ptr<Server> server_;
};

// ---------------------------------------------------------------------------------------------
// HTTP

using Headers = std::vector<std::pair<std::string, std::string>>;

/// One request on a fresh connection (Connection: close), 10 s deadline. On a transport error the
/// response is empty with result 0 and `*error` (when given) says why.
inline HttpRes httpCall(std::uint16_t port, http::verb verb, const std::string& target, std::string body = {},
                        const Headers& headers = {}, std::string* error = nullptr) {
  server::test::HttpClient client(port, 10'000ms);
  HttpRes res;
  res.result(0);
  if (client.connect_error) {
    if (error) *error = "connect: " + client.connect_error.message();
    return res;
  }
  http::request<http::string_body> req{verb, target, 11};
  req.set(http::field::host, "127.0.0.1");
  for (const auto& [k, v] : headers) req.set(k, v);
  req.keep_alive(false);
  req.body() = std::move(body);
  if (auto ec = client.write(std::move(req))) {
    if (error) *error = "write: " + ec.message();
    return res;
  }
  if (auto ec = client.read(res, verb == http::verb::head)) {
    if (error) *error = "read: " + ec.message();
    res = {};
    res.result(0);
  }
  return res;
}

inline json jsonBody(const HttpRes& res) { return json::parse(res.body(), nullptr, false); }

inline std::string describe(const HttpRes& res) {
  return std::to_string(res.result_int()) + " " + std::string(res[http::field::content_type]) + ": " +
         res.body().substr(0, 400);
}

/// An RFC 9457 answer: `status`, application/problem+json, "status" equal, "detail" containing
/// `detail_part` (case-sensitive).
inline ::testing::AssertionResult isProblem(const HttpRes& res, int status, const std::string& detail_part) {
  if (res.result_int() != static_cast<unsigned>(status))
    return ::testing::AssertionFailure() << "expected " << status << ", got " << describe(res);
  if (res[http::field::content_type] != "application/problem+json")
    return ::testing::AssertionFailure() << "not application/problem+json: " << describe(res);
  const json body = jsonBody(res);
  if (!body.is_object() || body.value("status", 0) != status || !body.contains("detail") || !body["detail"].is_string())
    return ::testing::AssertionFailure() << "not a problem body: " << describe(res);
  if (body["detail"].get<std::string>().find(detail_part) == std::string::npos)
    return ::testing::AssertionFailure() << "detail does not name \"" << detail_part << "\": " << describe(res);
  return ::testing::AssertionSuccess();
}

/// A session made over REST: the scene's mesh, the photo, sticker s1, `constraints` constraints.
struct RestSession {
  std::string id, image, sticker;
  std::vector<std::string> constraints;
  std::uint64_t revision = 0;
};

inline void createRestSession(std::uint16_t port, RestSession* out, int constraints = 12, const Headers& auth = {}) {
  const SceneData& scene = sceneData();
  HttpRes res = httpCall(port, http::verb::post, "/v1/sessions?format=obj", scene.obj, auth);
  ASSERT_EQ(res.result_int(), 201u) << describe(res);
  json body = jsonBody(res);
  ASSERT_TRUE(body.is_object() && body["id"].is_string()) << res.body();
  out->id = body["id"];
  ASSERT_EQ(out->id.size(), 32u);
  ASSERT_EQ(body["revision"], 0);
  const std::string base = "/v1/sessions/" + out->id;
  res = httpCall(port, http::verb::post, base + "/images", scene.photo, auth);
  ASSERT_EQ(res.result_int(), 201u) << describe(res);
  body = jsonBody(res);
  out->image = body.value("image", "");
  ASSERT_FALSE(out->image.empty()) << res.body();
  EXPECT_EQ(body["width"], scene.scene.image_width / 2);
  EXPECT_EQ(body["height"], scene.scene.image_height / 2);
  res = httpCall(port, http::verb::post, base + "/stickers", json{{"image", out->image}, {"name", "e2e"}}.dump(), auth);
  ASSERT_EQ(res.result_int(), 201u) << describe(res);
  body = jsonBody(res);
  ASSERT_EQ(body.value("created", ""), "s1") << res.body();
  ASSERT_EQ(body["revision"], 1);
  out->sticker = "s1";
  out->revision = 1;
  for (int k = 0; k < constraints; ++k) {
    res = httpCall(port, http::verb::post, base + "/stickers/s1/constraints", constraintBody(k).dump(), auth);
    ASSERT_EQ(res.result_int(), 201u) << describe(res);
    body = jsonBody(res);
    ASSERT_EQ(body["revision"], out->revision + 1) << res.body();
    out->revision = body["revision"];
    out->constraints.push_back(body.value("created", ""));
    ASSERT_FALSE(out->constraints.back().empty());
  }
}

// ---------------------------------------------------------------------------------------------
// Binary formats

inline LinearImage decodeImage(std::string_view bytes, const std::string& name) {
  auto image =
      readImageFromMemory(std::span<const uint8_t>(reinterpret_cast<const uint8_t*>(bytes.data()), bytes.size()), name);
  return image ? std::move(image).value() : LinearImage{};
}

inline double alphaShare(const LinearImage& image) {
  if (image.empty()) return 0;
  size_t covered = 0;
  for (size_t i = 3; i < image.rgba.size(); i += 4) covered += image.rgba[i] > 0;
  return static_cast<double>(covered) / (static_cast<double>(image.width) * image.height);
}

struct GlbChunks {
  json gltf;        // discarded when the GLB is malformed
  std::string bin;  // the BIN chunk (may be empty)
};

inline uint32_t le32(const char* p) {
  uint32_t v = 0;
  for (int k = 3; k >= 0; --k) v = (v << 8) | static_cast<unsigned char>(p[k]);
  return v;
}

inline GlbChunks parseGlb(std::string_view glb) {
  GlbChunks c;
  c.gltf = json(json::value_t::discarded);
  if (glb.size() < 20 || glb.substr(0, 4) != "glTF" || le32(glb.data() + 8) != glb.size()) return c;
  size_t at = 12;
  while (at + 8 <= glb.size()) {
    const uint32_t length = le32(glb.data() + at), type = le32(glb.data() + at + 4);
    if (at + 8 + length > glb.size()) return c;
    const std::string_view chunk = glb.substr(at + 8, length);
    if (type == 0x4E4F534Au) c.gltf = json::parse(chunk, nullptr, false);
    if (type == 0x004E4942u) c.bin = std::string(chunk);
    at += 8 + length;
  }
  return c;
}

/// The Draco bitstream of the first primitive's KHR_draco_mesh_compression (empty when absent).
inline std::string dracoBuffer(const GlbChunks& c) {
  if (!c.gltf.is_object()) return {};
  const json* ext = nullptr;
  try {
    ext = &c.gltf.at("meshes").at(0).at("primitives").at(0).at("extensions").at("KHR_draco_mesh_compression");
    const json& view = c.gltf.at("bufferViews").at(ext->at("bufferView").get<size_t>());
    const size_t offset = view.value("byteOffset", size_t{0}), length = view.at("byteLength");
    if (offset + length > c.bin.size()) return {};
    return c.bin.substr(offset, length);
  } catch (const json::exception&) {
    return {};
  }
}

/// Runs the Khronos glTF Validator (tests/export/validate_gltf.mjs) on `files`: its JSON report
/// (discarded when its output is not JSON). The caller skips first when
/// flexi::test::missingGltfValidator() says it cannot run.
inline json validateGltf(const std::vector<std::filesystem::path>& files, std::string* output) {
  const std::filesystem::path node = FLEXI_NODE_EXECUTABLE, dir = FLEXI_EXPORT_TESTS_DIR;
  std::string command = shellQuote(node.string()) + " " + shellQuote((dir / "validate_gltf.mjs").string());
  for (const auto& f : files) command += " " + shellQuote(f.string());
  runCommand(command, output);
  return json::parse(*output, nullptr, false);
}

/// Decodes a Draco bitstream with Debian's draco_decoder into OBJ and reads it back: the face
/// count, -1 when decoding failed (`*output` says why). The caller skips first when
/// flexi::test::missingDracoDecoder() says the tool is not there.
inline int dracoDecodedFaces(const std::string& drc, const std::filesystem::path& dir, std::string* output) {
  const std::filesystem::path decoder = FLEXI_DRACO_DECODER_EXECUTABLE;
  const std::filesystem::path in = dir / "mesh.drc", out = dir / "mesh_decoded.obj";
  writeFile(in, drc);
  const int rc = runCommand(
      shellQuote(decoder.string()) + " -i " + shellQuote(in.string()) + " -o " + shellQuote(out.string()), output);
  if (rc != 0) return -1;
  auto mesh = readMesh(out.string());
  if (!mesh) {
    *output += mesh.status().toString();
    return -1;
  }
  return mesh->numFaces();
}

// ---------------------------------------------------------------------------------------------
// WebSocket

/// The 16-byte header of the server's binary frames (protocol/wire.h).
struct FrameHeader {
  int opcode = 0, format = 0, flags = 0;
  uint64_t revision = 0;
  int width = 0, height = 0;
};

inline FrameHeader parseFrameHeader(std::string_view m) {
  FrameHeader h;
  if (m.size() < 16) return h;
  auto u8 = [&](size_t i) { return static_cast<unsigned char>(m[i]); };
  h.opcode = u8(0);
  h.format = u8(1);
  h.flags = u8(2);
  for (int k = 7; k >= 0; --k) h.revision = (h.revision << 8) | u8(4 + k);
  h.width = u8(12) | (u8(13) << 8);
  h.height = u8(14) | (u8(15) << 8);
  return h;
}

/// A WebSocket client of /v1/sessions/{id}/ws that keeps every message it read, in order.
class SessionWs {
 public:
  struct Msg {
    bool binary = false;
    std::string data;
    json j;         // text messages, parsed
    FrameHeader h;  // binary messages
  };

  explicit SessionWs(std::chrono::milliseconds deadline = 10'000ms) : ws(deadline) {}

  boost::system::error_code connect(std::uint16_t port, const std::string& session,
                                    const std::string& subprotocols = "flexistickers.v1") {
    return ws.connect(port, "/v1/sessions/" + session + "/ws", subprotocols);
  }
  boost::system::error_code send(const json& msg) { return ws.write(msg.dump()); }

  /// Reads messages until one satisfies `pred` (returned) or `timeout` passes / the connection
  /// fails (then nullptr). Every message read is appended to `log`. The deadline is the TCP
  /// stream's expiry: once it passes, the connection is closed (use it last).
  const Msg* readUntil(const std::function<bool(const Msg&)>& pred, std::chrono::milliseconds timeout = 10'000ms) {
    namespace beast = boost::beast;
    const auto end = std::chrono::steady_clock::now() + timeout;
    for (;;) {
      beast::flat_buffer buf;
      beast::get_lowest_layer(ws.ws).expires_at(end);
      const boost::system::error_code ec = server::test::runOp(ws.ioc, [&](auto h) { ws.ws.async_read(buf, h); });
      if (ec) {
        last_error = ec;
        return nullptr;
      }
      Msg msg;
      msg.binary = ws.ws.got_binary();
      msg.data = beast::buffers_to_string(buf.data());
      if (msg.binary) {
        msg.h = parseFrameHeader(msg.data);
      } else {
        msg.j = json::parse(msg.data, nullptr, false);
      }
      log.push_back(std::move(msg));
      if (pred(log.back())) return &log.back();
    }
  }
  /// The next text message with "op" == op.
  const Msg* readOp(const std::string& op, std::chrono::milliseconds timeout = 10'000ms) {
    return readUntil([&](const Msg& m) { return !m.binary && m.j.is_object() && m.j.value("op", "") == op; }, timeout);
  }

  server::test::WsClient ws;
  std::deque<Msg> log;  // deque: pointers returned by readUntil stay valid
  boost::system::error_code last_error;
};

// ---------------------------------------------------------------------------------------------
// A child process (the real `flexistickers serve`)

/// Starts `argv` with stdin from /dev/null, stdout to /dev/null and stderr into a pipe drained by a
/// thread. The destructor SIGKILLs it if still running and reaps it (also on failure paths).
class ChildProcess {
 public:
  explicit ChildProcess(const std::vector<std::string>& argv) {
    int fds[2];
    if (::pipe2(fds, O_CLOEXEC) != 0) throw std::runtime_error("pipe failed");
    pid_ = ::fork();
    if (pid_ < 0) throw std::runtime_error("fork failed");
    if (pid_ == 0) {
      const int null = ::open("/dev/null", O_RDWR);
      ::dup2(null, 0);
      ::dup2(null, 1);
      ::dup2(fds[1], 2);
      std::vector<char*> args;
      for (const std::string& a : argv) args.push_back(const_cast<char*>(a.c_str()));
      args.push_back(nullptr);
      ::execv(args[0], args.data());
      ::_exit(127);
    }
    ::close(fds[1]);
    reader_ = std::thread([this, fd = fds[0]] {
      char buf[4096];
      for (;;) {
        const ssize_t n = ::read(fd, buf, sizeof buf);
        if (n <= 0) break;
        std::lock_guard<std::mutex> lock(mu_);
        stderr_.append(buf, static_cast<size_t>(n));
      }
      ::close(fd);
    });
  }
  ~ChildProcess() {
    if (running()) kill(SIGKILL);
    waitExit(5000ms);
    if (reader_.joinable()) reader_.join();
  }
  ChildProcess(const ChildProcess&) = delete;
  ChildProcess& operator=(const ChildProcess&) = delete;

  pid_t pid() const { return pid_; }
  bool running() const { return pid_ > 0 && !reaped_; }
  void kill(int sig) {
    if (running()) ::kill(pid_, sig);
  }
  /// Waits for the exit; its wait status, or nothing when still running after `timeout`.
  std::optional<int> waitExit(std::chrono::milliseconds timeout) {
    if (reaped_) return status_;
    const auto end = std::chrono::steady_clock::now() + timeout;
    for (;;) {
      int status = 0;
      const pid_t r = ::waitpid(pid_, &status, WNOHANG);
      if (r == pid_) {
        reaped_ = true;
        status_ = status;
        return status;
      }
      if (std::chrono::steady_clock::now() > end) return std::nullopt;
      std::this_thread::sleep_for(5ms);
    }
  }
  std::string stderrText() {
    std::lock_guard<std::mutex> lock(mu_);
    return stderr_;
  }
  /// Waits until stderr contains `needle`; the text after it up to the end of its line.
  std::optional<std::string> waitForLine(const std::string& needle, std::chrono::milliseconds timeout) {
    const auto end = std::chrono::steady_clock::now() + timeout;
    for (;;) {
      {
        std::lock_guard<std::mutex> lock(mu_);
        const size_t at = stderr_.find(needle);
        if (at != std::string::npos) {
          const size_t eol = stderr_.find('\n', at);
          if (eol != std::string::npos) return stderr_.substr(at + needle.size(), eol - at - needle.size());
        }
      }
      if (std::chrono::steady_clock::now() > end || (reaped_ || waitExit(0ms))) return std::nullopt;
      std::this_thread::sleep_for(5ms);
    }
  }

 private:
  pid_t pid_ = -1;
  bool reaped_ = false;
  int status_ = 0;
  std::thread reader_;
  std::mutex mu_;
  std::string stderr_;
};

}  // namespace flexi::server::e2e
