// Hostile clients against the real server over real sockets (issue 12): nested JSON that used to
// crash it, a GLB that lies about its counts, clients that never read, slowloris, the small
// contract breaks, and session deletion. Each test fails on the defect it is named after.
#include <arpa/inet.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <sys/resource.h>
#include <sys/socket.h>

#include <gtest/gtest.h>

#include "tests/server/app/e2e_test_util.h"

namespace flexi::server::e2e {
namespace {

// ---------------------------------------------------------------------------------------------
// Raw sockets: a client from any 127.0.0.x address, with a small receive window when asked.

/// A blocking TCP socket from `source` to 127.0.0.1:port (-1 on failure). `rcvbuf` > 0 shrinks the
/// receive buffer before connecting, so that a client that never reads stops the server's writes
/// after a few KB instead of letting the kernel buffer megabytes.
int rawConnect(std::uint16_t port, const char* source = "127.0.0.1", int rcvbuf = 0) {
  const int fd = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (fd < 0) return -1;
  if (rcvbuf > 0) ::setsockopt(fd, SOL_SOCKET, SO_RCVBUF, &rcvbuf, sizeof rcvbuf);
  sockaddr_in from{};
  from.sin_family = AF_INET;
  ::inet_pton(AF_INET, source, &from.sin_addr);
  sockaddr_in to{};
  to.sin_family = AF_INET;
  to.sin_port = htons(port);
  ::inet_pton(AF_INET, "127.0.0.1", &to.sin_addr);
  timeval tv{10, 0};
  ::setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
  ::setsockopt(fd, SOL_SOCKET, SO_SNDTIMEO, &tv, sizeof tv);
  if (::bind(fd, reinterpret_cast<sockaddr*>(&from), sizeof from) != 0 ||
      ::connect(fd, reinterpret_cast<sockaddr*>(&to), sizeof to) != 0) {
    ::close(fd);
    return -1;
  }
  return fd;
}

bool sendAll(int fd, std::string_view bytes) {
  while (!bytes.empty()) {
    const ssize_t n = ::send(fd, bytes.data(), bytes.size(), MSG_NOSIGNAL);
    if (n <= 0) return false;
    bytes.remove_prefix(static_cast<size_t>(n));
  }
  return true;
}

/// Everything the peer sends until it closes or `timeout` passes.
std::string recvUntilClosed(int fd, std::chrono::milliseconds timeout) {
  std::string out;
  const auto end = std::chrono::steady_clock::now() + timeout;
  while (std::chrono::steady_clock::now() < end) {
    pollfd p{fd, POLLIN, 0};
    if (::poll(&p, 1, 50) <= 0) continue;
    char buf[4096];
    const ssize_t n = ::recv(fd, buf, sizeof buf, 0);
    if (n <= 0) break;
    out.append(buf, static_cast<size_t>(n));
  }
  return out;
}

/// The status of the HTTP answer in `reply` ("HTTP/1.1 429 ..."), 0 when there is none.
int statusOf(const std::string& reply) {
  if (reply.rfind("HTTP/1.1 ", 0) != 0 || reply.size() < 12) return 0;
  return std::atoi(reply.substr(9, 3).c_str());
}

/// GET `target` from `source` on a fresh connection: the status (0 on failure) and the time it took.
std::pair<int, double> timedGet(std::uint16_t port, const std::string& target, const char* source) {
  const auto t0 = std::chrono::steady_clock::now();
  const int fd = rawConnect(port, source);
  if (fd < 0) return {0, 0.0};
  const auto t1 = std::chrono::steady_clock::now();
  sendAll(fd, "GET " + target + " HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n");
  const std::string reply = recvUntilClosed(fd, 5000ms);
  if (std::getenv("FLEXI_DEBUG_PROBE") && std::chrono::steady_clock::now() - t0 > 20ms)
    std::printf("probe: connect %.1f ms, answer %.1f ms\n", std::chrono::duration<double, std::milli>(t1 - t0).count(),
                std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t1).count());
  ::close(fd);
  return {statusOf(reply), std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count()};
}

std::string upgradeRequest(const std::string& target, const std::string& extra_headers = {}) {
  return "GET " + target +
         " HTTP/1.1\r\nHost: 127.0.0.1\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
         "Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n"
         "Sec-WebSocket-Protocol: flexistickers.v1\r\n" +
         extra_headers + "\r\n";
}

/// Peak resident memory of this process so far (VmHWM), bytes.
std::uint64_t peakRss() {
  std::ifstream in("/proc/self/status");
  std::string line;
  while (std::getline(in, line))
    if (line.rfind("VmHWM:", 0) == 0) return std::stoull(line.substr(6)) * 1024;
  return 0;
}

std::string nestedObjects(int depth) {
  std::string s;
  for (int k = 0; k < depth; ++k) s += "{\"a\":";
  return s + "1" + std::string(static_cast<size_t>(depth), '}');
}

// ---------------------------------------------------------------------------------------------
// 1. Nested JSON: the remote crash, against the real `flexistickers serve` in its default
//    configuration (demo on, no token: GET /v1/demo hands anyone a session id).

TEST(HardeningE2E, DeeplyNestedJsonIsRefusedAndTheServerLives) {
  const TempDir dir("nested");
  ChildProcess serve({FLEXI_CLI_PATH, "serve", "--host", "127.0.0.1", "--port", "0", "--data",
                      (dir.path() / "data").string(), "--renderer", "cpu", "--atlas-size", "256", "--workers", "2"});
  const auto serving = serve.waitForLine("serving on http://127.0.0.1:", 60s);
  ASSERT_TRUE(serving) << serve.stderrText();
  const auto port = static_cast<std::uint16_t>(std::atoi(serving->c_str()));
  HttpRes res = httpCall(port, http::verb::get, "/v1/demo");
  ASSERT_EQ(res.result_int(), 200u) << describe(res);
  const std::string base = "/v1/sessions/" + jsonBody(res)["session"].get<std::string>();
  res = httpCall(port, http::verb::get, base);
  ASSERT_EQ(res.result_int(), 200u);
  const uint64_t revision = jsonBody(res)["revision"];

  // The bodies of issue 12: 70,000 levels of objects in a field the edit ignores, 300,000 of arrays.
  const std::string objects = R"({"op":"undo","x":)" + nestedObjects(70000) + "}";
  const std::string arrays = R"({"image":"x","name":)" + std::string(300000, '[') + std::string(300000, ']') + "}";
  EXPECT_TRUE(isProblem(httpCall(port, http::verb::post, base + "/edits", objects), 400, "nested deeper than 64"));
  EXPECT_TRUE(isProblem(httpCall(port, http::verb::post, base + "/stickers", arrays), 400, "nested deeper than 64"));
  EXPECT_TRUE(isProblem(httpCall(port, http::verb::patch, base + "/stickers/s1", arrays), 400, "64"));
  // Duplicate keys: two readers of the same text must not disagree on what it says.
  EXPECT_TRUE(isProblem(httpCall(port, http::verb::post, base + "/edits", R"({"op":"redo","op":"undo"})"), 400,
                        "duplicate key \"op\""));

  SessionWs ws;
  ASSERT_FALSE(ws.connect(port, jsonBody(httpCall(port, http::verb::get, "/v1/demo"))["session"]));
  ASSERT_TRUE(ws.readOp("hello", 30s));
  ASSERT_FALSE(ws.ws.write(objects));
  const auto* err = ws.readOp("error");
  ASSERT_TRUE(err) << serve.stderrText();
  EXPECT_EQ(err->j["status"], 400);
  EXPECT_NE(err->j["message"].get<std::string>().find("nested deeper than 64"), std::string::npos) << err->data;
  // A ping nested 2.5M deep (parsed fine before, now refused as deep) and a duplicate-key edit.
  ASSERT_FALSE(ws.ws.write(R"({"op":"ping","x":)" + std::string(2'500'000, '[') + std::string(2'500'000, ']') + "}"));
  err = ws.readOp("error");
  ASSERT_TRUE(err);
  EXPECT_EQ(err->j["status"], 400);
  ASSERT_FALSE(ws.ws.write(R"({"op":"ping","seq":1,"seq":2})"));
  err = ws.readOp("error");
  ASSERT_TRUE(err);
  EXPECT_NE(err->j["message"].get<std::string>().find("duplicate key \"seq\""), std::string::npos) << err->data;
  // The connection, the session and the process are fine.
  ASSERT_FALSE(ws.send({{"op", "ping"}, {"seq", 7}}));
  const auto* pong = ws.readOp("pong");
  ASSERT_TRUE(pong);
  EXPECT_EQ(pong->j["seq"], 7);
  EXPECT_TRUE(serve.running());
  EXPECT_EQ(httpCall(port, http::verb::get, "/healthz").result_int(), 200u);
  res = httpCall(port, http::verb::get, base);
  EXPECT_EQ(jsonBody(res)["revision"], revision) << "a refused edit changed the session";
  res = httpCall(port, http::verb::patch, base + "/stickers/s1", R"({"name": "still editable"})");
  EXPECT_EQ(res.result_int(), 200u) << describe(res);
  EXPECT_EQ(jsonBody(res)["revision"], revision + 1);
}

// ---------------------------------------------------------------------------------------------
// 2. A GLB that lies about its counts is refused before anything is allocated for them.

std::string glbWithIndices(const json& indices_accessor, std::size_t bin_bytes) {
  json gltf = {{"asset", {{"version", "2.0"}}},
               {"buffers", {{{"byteLength", bin_bytes}}}},
               {"bufferViews", {{{"buffer", 0}, {"byteOffset", 0}, {"byteLength", 36}},
                                {{"buffer", 0}, {"byteOffset", 36}, {"byteLength", bin_bytes - 36}}}},
               {"accessors",
                {{{"bufferView", 0}, {"componentType", 5126}, {"count", 3}, {"type", "VEC3"}}, indices_accessor}},
               {"meshes", {{{"primitives", {{{"attributes", {{"POSITION", 0}}}, {"indices", 1}}}}}}},
               {"nodes", {{{"mesh", 0}}}},
               {"scenes", {{{"nodes", {0}}}}},
               {"scene", 0}};
  std::string text = gltf.dump();
  while (text.size() % 4) text += ' ';
  std::string bin(bin_bytes, '\0');
  const float positions[9] = {0, 0, 0, 1, 0, 0, 0, 1, 0};
  std::memcpy(bin.data(), positions, sizeof positions);
  auto le32 = [](std::string& out, uint32_t v) {
    for (int k = 0; k < 4; ++k) out += static_cast<char>((v >> (8 * k)) & 0xff);
  };
  std::string glb = "glTF";
  le32(glb, 2);
  le32(glb, static_cast<uint32_t>(12 + 8 + text.size() + 8 + bin.size()));
  le32(glb, static_cast<uint32_t>(text.size()));
  le32(glb, 0x4E4F534A);
  glb += text;
  le32(glb, static_cast<uint32_t>(bin.size()));
  le32(glb, 0x004E4942);
  glb += bin;
  return glb;
}

TEST(HardeningE2E, LyingGlbCountsAreRefusedBeforeAllocating) {
  ServerFixture server;
  const std::uint64_t before = peakRss();
  // No bufferView: 300M indices "of zeros" that no byte of the 520-byte file backs.
  const std::string unbacked =
      glbWithIndices({{"componentType", 5125}, {"count", 300'000'000}, {"type", "SCALAR"}}, 48);
  EXPECT_LT(unbacked.size(), 600u);
  HttpRes res = httpCall(server.port(), http::verb::post, "/v1/sessions?format=glb", unbacked);
  EXPECT_TRUE(res.result_int() == 400u || res.result_int() == 413u) << describe(res);
  EXPECT_NE(res.body().find("accessors[1]"), std::string::npos) << describe(res);
  // A 12-byte bufferView declared to hold 300M indices.
  const std::string small_view =
      glbWithIndices({{"bufferView", 1}, {"componentType", 5125}, {"count", 300'000'000}, {"type", "SCALAR"}}, 48);
  res = httpCall(server.port(), http::verb::post, "/v1/sessions?format=glb", small_view);
  EXPECT_TRUE(res.result_int() == 400u || res.result_int() == 413u) << describe(res);
  EXPECT_NE(res.body().find("accessors[1]"), std::string::npos) << describe(res);
  // The one-shot route reads meshes the same way.
  auto part = [](const std::string& name, const std::string& body) {
    return "--B\r\nContent-Disposition: form-data; name=\"" + name + "\"; filename=\"m.glb\"\r\n\r\n" + body + "\r\n";
  };
  const std::string form = part("mesh", unbacked) + part("image", sceneData().photo) +
                           part("constraints", R"({"constraints": []})") + "--B--\r\n";
  res = httpCall(server.port(), http::verb::post, "/v1/texture", form,
                 {{"Content-Type", "multipart/form-data; boundary=B"}});
  EXPECT_TRUE(res.result_int() == 400u || res.result_int() == 413u) << describe(res);
  EXPECT_NE(res.body().find("accessors[1]"), std::string::npos) << describe(res);
  // 300M uint32 indices as doubles are 2.4 GB: nothing near that was ever resident.
  EXPECT_LT(peakRss() - before, 200u << 20) << "peak RSS grew by " << ((peakRss() - before) >> 20) << " MB";
  EXPECT_EQ(httpCall(server.port(), http::verb::get, "/healthz").result_int(), 200u);
}

TEST(HardeningE2E, MeshesAreReadWithTheServersFaceLimit) {
  // --max-faces reaches the reader: a mesh over it is refused as such (413), not after building it.
  FixtureOptions fo;
  fo.manager = [](ManagerOptions& mo) { mo.max_mesh_faces = 1000; };
  ServerFixture server(fo);
  const HttpRes res = httpCall(server.port(), http::verb::post, "/v1/sessions?format=obj", sceneData().obj);
  EXPECT_TRUE(isProblem(res, 413, "1000"));
  EXPECT_EQ(server.manager().meshReadOptions().max_faces, 1000);
  EXPECT_LE(server.manager().meshReadOptions().max_vertices, 3002);
}

// ---------------------------------------------------------------------------------------------
// 3. Clients that never read: the server-wide outbound budget.

TEST(HardeningE2E, ClientsThatNeverReadCannotTakeTheServersMemory) {
  constexpr std::size_t kBudget = 3u << 20;
  FixtureOptions fo;
  fo.server = [](ServerOptions& so) {
    so.ws_total_queue_bytes = kBudget;
    so.max_websockets_per_address = 0;  // this test is about the global budget
    so.max_connections_per_address = 0;
    so.max_connections = 2048;
  };
  // Full 1024² frames (hundreds of KB each): more than the kernel's socket buffers of a client
  // that does not read can absorb, so that the queues fill whatever the scheduling.
  fo.manager = [](ManagerOptions& mo) { mo.texturing.atlas_size = 1024; };
  ServerFixture server(fo);
  RestSession session;
  ASSERT_NO_FATAL_FAILURE(createRestSession(server.port(), &session, 8));
  // Painted once, so that every join gets a frame.
  ASSERT_EQ(httpCall(server.port(), http::verb::get, "/v1/sessions/" + session.id + "/atlas").result_int(), 200u);

  std::atomic<bool> storming{true};
  std::atomic<std::uint64_t> max_queued{0};
  double worst_healthz = 0;
  int healthz_failures = 0, probes = 0;
  std::vector<double> latencies;
  std::thread probe([&] {
    while (storming) {
      const auto [status, seconds] = timedGet(server.port(), "/healthz", "127.0.0.2");
      ++probes;
      if (status != 200) ++healthz_failures;
      worst_healthz = std::max(worst_healthz, seconds);
      latencies.push_back(seconds);
      max_queued = std::max<std::uint64_t>(max_queued, server.server().metrics().ws_queued_bytes);
      std::this_thread::sleep_for(20ms);
    }
  });
  const std::uint64_t rss_before = peakRss();
  std::vector<int> fds;
  const std::string upgrade = upgradeRequest("/v1/sessions/" + session.id + "/ws");
  for (int k = 0; k < 400; ++k) {
    const int fd = rawConnect(server.port(), "127.0.0.1", 2048);
    if (fd < 0) break;
    sendAll(fd, upgrade);  // and never read
    fds.push_back(fd);
    if (k % 50 == 0) max_queued = std::max<std::uint64_t>(max_queued, server.server().metrics().ws_queued_bytes);
  }
  std::this_thread::sleep_for(3s);  // the joins' hellos, meshes and frames are queued by now
  storming = false;
  probe.join();
  const TransportMetricsSnapshot m = server.server().metrics();
  for (int fd : fds) ::close(fd);

  std::sort(latencies.begin(), latencies.end());
  if (!latencies.empty())
    std::printf("[ storm ] /healthz p50 %.1f ms, p90 %.1f ms\n", latencies[latencies.size() / 2] * 1e3,
                latencies[latencies.size() * 9 / 10] * 1e3);
  std::printf("[ storm ] %zu clients; /healthz worst %.1f ms over %d probes; queued max %.2f MB (budget %.1f MB); "
              "budget closes %llu, 503s %llu, peak RSS +%llu MB\n",
              fds.size(), worst_healthz * 1e3, probes, max_queued.load() / 1048576.0, kBudget / 1048576.0,
              static_cast<unsigned long long>(m.budget_closes), static_cast<unsigned long long>(m.rejected_503),
              static_cast<unsigned long long>((peakRss() - rss_before) >> 20));
  EXPECT_EQ(fds.size(), 400u);
  EXPECT_GT(probes, 10);
  EXPECT_EQ(healthz_failures, 0);
  // Liveness never waits behind the joins' handlers (answered by the transport on its I/O thread):
  // behind them it would wait for 400 joins' frames, seconds. The bounds leave room for the shared
  // 2-core CI machine's scheduler, which ctest -j2 keeps busy (p50 0.2 ms, p90 0.4 ms here; the
  // worst of ~140 probes has been 86–100 ms, once just over a 100 ms bound).
  ASSERT_FALSE(latencies.empty());
  EXPECT_LT(latencies[latencies.size() * 9 / 10], 0.025) << "p90 of /healthz during the storm";
  EXPECT_LT(worst_healthz, 0.500) << "slowest /healthz during the storm: " << worst_healthz << " s";
  // The budget held. It may be passed by the few messages accepted while the slowest readers'
  // queues are being dropped on their own strands (a full 1024² frame here is about 1 MB; over
  // 12 runs on the 2-core VM the peak was 3.7–5.7 MB, where without the budget it is ~400 MB).
  EXPECT_LE(max_queued.load(), kBudget + (4u << 20)) << "queued " << max_queued << " bytes";
  EXPECT_GT(m.budget_closes + m.rejected_503, 0u) << "the storm never reached the budget: the test proves nothing";
  EXPECT_LT(peakRss() - rss_before, kBudget + (96u << 20));
  // Everyone else is still served.
  SessionWs ok;
  ASSERT_FALSE(ok.connect(server.port(), session.id));
  EXPECT_TRUE(ok.readOp("hello"));
}

TEST(HardeningE2E, WebSocketsPerAddressAreLimitedAndProxiesNameTheirClients) {
  FixtureOptions fo;
  fo.server = [](ServerOptions& so) {
    so.max_websockets_per_address = 2;
    so.trusted_proxies = {"127.0.0.3"};
  };
  ServerFixture server(fo);
  RestSession session;
  ASSERT_NO_FATAL_FAILURE(createRestSession(server.port(), &session, 0));
  const std::string target = "/v1/sessions/" + session.id + "/ws";
  auto upgradeStatus = [&](const char* source, const std::string& headers, int* keep) {
    const int fd = rawConnect(server.port(), source);
    sendAll(fd, upgradeRequest(target, headers));
    char buf[512];
    const ssize_t n = ::recv(fd, buf, sizeof buf, 0);
    *keep = fd;
    return n > 12 ? statusOf(std::string(buf, static_cast<size_t>(n))) : 0;
  };
  int a, b, c, d, e, f;
  EXPECT_EQ(upgradeStatus("127.0.0.1", "", &a), 101);
  EXPECT_EQ(upgradeStatus("127.0.0.1", "", &b), 101);
  EXPECT_EQ(upgradeStatus("127.0.0.1", "", &c), 429);
  EXPECT_EQ(upgradeStatus("127.0.0.2", "", &d), 101);  // another client
  // Behind the trusted proxy, its X-Forwarded-For's last address is the client.
  EXPECT_EQ(upgradeStatus("127.0.0.3", "X-Forwarded-For: 10.0.0.9, 10.0.0.1\r\n", &e), 101);
  int g, h;
  EXPECT_EQ(upgradeStatus("127.0.0.3", "X-Forwarded-For: 10.0.0.1\r\n", &g), 101);
  EXPECT_EQ(upgradeStatus("127.0.0.3", "X-Forwarded-For: 10.0.0.1\r\n", &h), 429);
  EXPECT_EQ(upgradeStatus("127.0.0.3", "X-Forwarded-For: 10.0.0.2\r\n", &f), 101);
  for (int fd : {a, b, c, d, e, f, g, h}) ::close(fd);
  // Closed ones free their slot.
  ASSERT_TRUE(test::waitFor([&] { return server.server().metrics().open_websockets == 0; }));
  int again;
  EXPECT_EQ(upgradeStatus("127.0.0.1", "", &again), 101);
  ::close(again);
}

// ---------------------------------------------------------------------------------------------
// 4. Slowloris from one address does not lock the others out.

TEST(HardeningE2E, SlowlorisFromOneAddressDoesNotLockOthersOut) {
  FixtureOptions fo;
  fo.server = [](ServerOptions& so) {
    so.max_connections = 120;
    so.max_connections_per_address = 20;
    so.first_header_timeout = 2000ms;
    so.header_timeout = 30'000ms;
  };
  ServerFixture server(fo);
  // 120 connections trickling a request line from 127.0.0.1: as many as max_connections.
  std::vector<int> attack;
  for (int k = 0; k < 120; ++k) {
    const int fd = rawConnect(server.port(), "127.0.0.1");
    ASSERT_GE(fd, 0);
    sendAll(fd, "GET /readyz HT");
    attack.push_back(fd);
  }
  // Those past the per-address limit are told so at once (not after a header timeout).
  int told = 0;
  for (size_t k = 20; k < attack.size(); ++k) {
    const std::string reply = recvUntilClosed(attack[k], 2000ms);
    told += statusOf(reply) == 429;
  }
  EXPECT_EQ(told, 100);
  // Those are closed after their answer (a short linger); the 20 trickling ones still hold slots.
  ASSERT_TRUE(test::waitFor([&] { return server.server().metrics().open_connections <= 20; }, 5000ms));
  // A well-behaved client from another address is served by the application during the attack.
  const auto [status, seconds] = timedGet(server.port(), "/readyz", "127.0.0.2");
  EXPECT_EQ(status, 200) << "locked out during the attack";
  // The 20 that hold slots are dropped after first_header_timeout (2 s), not header_timeout (30 s).
  const auto t0 = std::chrono::steady_clock::now();
  for (int k = 0; k < 20; ++k) {
    sendAll(attack[static_cast<size_t>(k)], "T");  // still trickling
    recvUntilClosed(attack[static_cast<size_t>(k)], 10'000ms);
  }
  EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(), 10.0);
  for (int fd : attack) ::close(fd);
  EXPECT_EQ(timedGet(server.port(), "/readyz", "127.0.0.1").first, 200);
  EXPECT_GE(server.server().metrics().rejected_429, 100u);
}

// ---------------------------------------------------------------------------------------------
// 5. Small contract breaks.

TEST(HardeningE2E, ContractDetails) {
  FixtureOptions fo;
  fo.bearer_token = "s3cret";
  fo.manager = [](ManagerOptions& mo) { mo.limits.max_constraints_per_sticker = 3; };
  ServerFixture server(fo);
  const auto port = server.port();
  // The auth scheme is case-insensitive (RFC 9110 §11.1).
  for (const char* auth : {"Bearer s3cret", "bearer s3cret", "BEARER  s3cret"})
    EXPECT_EQ(httpCall(port, http::verb::get, "/v1/demo", "", {{"Authorization", auth}}).result_int(), 404u) << auth;
  EXPECT_EQ(httpCall(port, http::verb::get, "/v1/demo", "", {{"Authorization", "bearer wrong"}}).result_int(), 401u);
  EXPECT_EQ(httpCall(port, http::verb::get, "/v1/demo", "", {{"Authorization", "Basic s3cret"}}).result_int(), 401u);
  const Headers auth = {{"Authorization", "bearer s3cret"}};

  // Operational routes are read-only.
  for (auto [verb, target] : {std::pair{http::verb::trace, "/healthz"}, {http::verb::delete_, "/metrics"},
                              {http::verb::post, "/readyz"}, {http::verb::put, "/v1/openapi.json"}}) {
    const HttpRes r = httpCall(port, verb, target, "", auth);
    EXPECT_EQ(r.result_int(), 405u) << target << ": " << describe(r);
  }
  EXPECT_EQ(httpCall(port, http::verb::head, "/metrics", "", auth).result_int(), 200u);

  // Multipart with a missing or over-long boundary is malformed (400), not the wrong type (415).
  const Headers no_boundary = {auth[0], {"Content-Type", "multipart/form-data"}};
  EXPECT_TRUE(isProblem(httpCall(port, http::verb::post, "/v1/texture", "x", no_boundary), 400, "boundary"));
  const Headers long_boundary = {auth[0], {"Content-Type", "multipart/form-data; boundary=" + std::string(71, 'b')}};
  EXPECT_TRUE(isProblem(httpCall(port, http::verb::post, "/v1/texture", "x", long_boundary), 400, "70"));
  const Headers json_type = {auth[0], {"Content-Type", "application/json"}};
  EXPECT_EQ(httpCall(port, http::verb::post, "/v1/texture", "{}", json_type).result_int(), 415u);

  // A mesh whose faces are all degenerate is an invalid mesh (422), as the README says.
  const std::string flat = "v 0 0 0\nv 1 0 0\nv 2 0 0\nv 3 0 0\nf 1 2 3\nf 2 3 4\nf 1 1 2\n";
  EXPECT_TRUE(isProblem(httpCall(port, http::verb::post, "/v1/sessions?format=obj", flat, auth), 422, "degenerate"));

  // Duplicate keys are refused, naming the key.
  RestSession s;
  ASSERT_NO_FATAL_FAILURE(createRestSession(port, &s, 3, auth));
  const std::string base = "/v1/sessions/" + s.id;
  EXPECT_TRUE(isProblem(
      httpCall(port, http::verb::post, base + "/stickers/s1/constraints",
               R"({"mesh": {"vertex": 1}, "image": [1, 2], "image": [3, 4]})", auth),
      400, "duplicate key \"image\""));
  // At its constraint limit a sticker still says what is wrong with a bad constraint (422 before 413).
  EXPECT_TRUE(isProblem(httpCall(port, http::verb::post, base + "/stickers/s1/constraints",
                                 R"({"mesh": {"vertex": 99999999}, "image": [1, 2]})", auth),
                        422, "does not exist"));
  EXPECT_TRUE(isProblem(httpCall(port, http::verb::post, base + "/stickers/s1/constraints",
                                 R"({"mesh": {"vertex": 1}, "image": [1, 2]})", auth),
                        413, "at most 3 constraints"));

  // The WebSocket takes a lower-case scheme too, and the token as ?access_token=.
  {
    test::WsClient ws;
    ws.headers = {{"Authorization", "bearer s3cret"}};
    EXPECT_FALSE(ws.connect(port, base + "/ws"));
  }
  {
    test::WsClient ws;
    EXPECT_TRUE(ws.connect(port, base + "/ws"));  // without the token
  }
  {
    test::WsClient ws;
    EXPECT_FALSE(ws.connect(port, base + "/ws?access_token=s3cret"));
  }
  {
    test::WsClient ws;
    EXPECT_TRUE(ws.connect(port, base + "/ws?access_token=wrong"));
  }
}

// ---------------------------------------------------------------------------------------------
// 6. Sessions can be deleted, by request and by retention.

TEST(HardeningE2E, DeletingASessionRemovesItsDataAndClosesItsClients) {
  FixtureOptions fo;
  fo.demo_session = "0123456789abcdef0123456789abcdef";
  ServerFixture server(fo);
  const auto port = server.port();
  RestSession a, b;
  ASSERT_NO_FATAL_FAILURE(createRestSession(port, &a, 4));
  ASSERT_NO_FATAL_FAILURE(createRestSession(port, &b, 4));  // same mesh and photo bytes
  ASSERT_EQ(a.image, b.image);
  // A mask only A uses.
  Image8 mask;
  mask.width = sceneData().scene.image_width / 2;
  mask.height = sceneData().scene.image_height / 2;
  mask.rgba.assign(static_cast<size_t>(mask.width) * mask.height * 4, 255);
  const auto mask_png = encodeImage(mask);
  ASSERT_TRUE(mask_png);
  HttpRes res = httpCall(port, http::verb::post, "/v1/sessions/" + a.id + "/images",
                         std::string(mask_png->begin(), mask_png->end()));
  ASSERT_EQ(res.result_int(), 201u) << describe(res);
  const std::string mask_id = jsonBody(res)["image"];
  res = httpCall(port, http::verb::patch, "/v1/sessions/" + a.id + "/stickers/s1", json{{"mask", mask_id}}.dump());
  ASSERT_EQ(res.result_int(), 200u) << describe(res);
  const std::string mesh_id = jsonBody(httpCall(port, http::verb::get, "/v1/sessions/" + a.id))["mesh"]["asset"];

  SessionWs watcher;
  ASSERT_FALSE(watcher.connect(port, a.id));
  ASSERT_TRUE(watcher.readOp("hello"));

  res = httpCall(port, http::verb::delete_, "/v1/sessions/" + a.id);
  ASSERT_EQ(res.result_int(), 204u) << describe(res);
  EXPECT_TRUE(res.body().empty());
  // Its client is told and closed with the session-deleted code; it does not come back.
  const auto* told = watcher.readOp("error");
  ASSERT_TRUE(told);
  EXPECT_EQ(told->j["status"], 404);
  watcher.readUntil([](const SessionWs::Msg&) { return false; }, 5000ms);
  EXPECT_EQ(watcher.last_error, boost::beast::websocket::error::closed);
  EXPECT_EQ(watcher.ws.ws.reason().code, kSessionDeletedCloseCode);
  EXPECT_TRUE(isProblem(httpCall(port, http::verb::get, "/v1/sessions/" + a.id), 404, a.id));
  EXPECT_TRUE(isProblem(httpCall(port, http::verb::post, "/v1/sessions/" + a.id + "/undo"), 404, a.id));
  EXPECT_TRUE(isProblem(httpCall(port, http::verb::delete_, "/v1/sessions/" + a.id), 404, a.id));
  {
    test::WsClient late;
    EXPECT_TRUE(late.connect(port, "/v1/sessions/" + a.id + "/ws"));  // 404 before the upgrade
  }
  // Its journal is gone; the assets B shares stay, the one only A used is gone.
  EXPECT_FALSE(server.store().loadSession(a.id));
  EXPECT_FALSE(server.store().hasAsset(mask_id));
  EXPECT_TRUE(server.store().hasAsset(a.image));
  EXPECT_TRUE(server.store().hasAsset(mesh_id));
  res = httpCall(port, http::verb::get, "/v1/sessions/" + b.id + "/images/" + b.image);
  EXPECT_EQ(res.result_int(), 200u) << describe(res);
  // Deleting B, the last user, removes the shared ones too.
  ASSERT_EQ(httpCall(port, http::verb::delete_, "/v1/sessions/" + b.id).result_int(), 204u);
  EXPECT_FALSE(server.store().hasAsset(b.image));
  EXPECT_FALSE(server.store().hasAsset(mesh_id));
  // The demo session is everybody's.
  EXPECT_TRUE(isProblem(httpCall(port, http::verb::delete_, "/v1/sessions/" + fo.demo_session), 403, "demo"));
  EXPECT_TRUE(isProblem(httpCall(port, http::verb::delete_, "/v1/sessions/nope"), 404, "nope"));
}

TEST(HardeningE2E, IdleSessionsExpireAfterTheirTtl) {
  FixtureOptions fo;
  fo.manager = [](ManagerOptions& mo) { mo.session_ttl = std::chrono::seconds(3600); };
  ServerFixture server(fo);
  const auto port = server.port();
  RestSession idle, watched, pinned;
  ASSERT_NO_FATAL_FAILURE(createRestSession(port, &idle, 1));
  ASSERT_NO_FATAL_FAILURE(createRestSession(port, &watched, 1));
  ASSERT_NO_FATAL_FAILURE(createRestSession(port, &pinned, 1));
  server.manager().pin(pinned.id);
  SessionWs viewer;
  ASSERT_FALSE(viewer.connect(port, watched.id));
  ASSERT_TRUE(viewer.readOp("hello"));
  const int64_t now_ms =
      std::chrono::duration_cast<std::chrono::milliseconds>(std::chrono::system_clock::now().time_since_epoch())
          .count();
  // Within the TTL nothing goes.
  EXPECT_EQ(server.manager().sweepExpired(now_ms + 60'000), 0u);
  EXPECT_EQ(httpCall(port, http::verb::get, "/v1/sessions/" + idle.id).result_int(), 200u);
  // Two hours on, the idle one goes; the watched and the pinned one stay whatever their age.
  EXPECT_EQ(server.manager().sweepExpired(now_ms + 2 * 3600 * 1000), 1u);
  EXPECT_EQ(httpCall(port, http::verb::get, "/v1/sessions/" + idle.id).result_int(), 404u);
  EXPECT_FALSE(server.store().loadSession(idle.id));
  EXPECT_EQ(httpCall(port, http::verb::get, "/v1/sessions/" + watched.id).result_int(), 200u);
  EXPECT_EQ(httpCall(port, http::verb::get, "/v1/sessions/" + pinned.id).result_int(), 200u);
}

TEST(HardeningE2E, TheSweeperDeletesIdleSessionsByItself) {
  FixtureOptions fo;
  fo.manager = [](ManagerOptions& mo) { mo.session_ttl = std::chrono::seconds(1); };
  ServerFixture server(fo);
  RestSession s;
  ASSERT_NO_FATAL_FAILURE(createRestSession(server.port(), &s, 1));
  // Polled in the store: a GET would be activity that keeps the session alive.
  EXPECT_TRUE(test::waitFor([&] { return !server.store().loadSession(s.id); }, 15'000ms))
      << "a session idle for longer than its 1 s TTL was not deleted";
  EXPECT_EQ(httpCall(server.port(), http::verb::get, "/v1/sessions/" + s.id).result_int(), 404u);
}

}  // namespace
}  // namespace flexi::server::e2e
