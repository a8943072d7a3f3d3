// The protocol's golden examples (protocol/examples, protocol/README.md) against the server code,
// the C++ half of what tests/protocol/validate_examples.mjs checks with the JSON Schemas:
//   - edits/valid: applyEdit accepts each; then each through POST /v1/sessions/{id}/edits (undo and
//     redo included) on a real session;
//   - edits/invalid: applyEdit, REST and the WebSocket refuse each with the status and message of
//     expected_errors.json, and the session does not move;
//   - ws/client: every message is accepted by the WebSocket handler (replies ack / mapping / pong,
//     never error), in a scripted order;
//   - ws/server: each example has the shape (keys, JSON types, recursively) of a message the
//     server really sent in that run (the painter's error from a renderer made to fail once, the
//     unpainted preview from a drag); states parse with sessionStateFromJson and round-trip;
//   - the binary frames (mesh, atlas) carry the documented 16-byte header, and revisions only grow.
// No sockets: the Api's HTTP handler and WebSocket handler are called directly (a fake
// Connection records what the server sends).
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <filesystem>
#include <fstream>
#include <map>
#include <mutex>
#include <set>
#include <sstream>
#include <thread>

#include "core/image/image_io.h"
#include "server/app/api.h"
#include "server/app/session_state_json.h"
#include "server/app/session_manager.h"
#include "server/app/session_state.h"
#include "server/store/sqlite_store.h"
#include "tests/server/app/holding_store.h"

namespace flexi::server {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

const fs::path kExamples = fs::path(FLEXI_PROTOCOL_DIR) / "examples";
// A 10 x 10 vertex grid: 100 vertices, 162 triangles (what expected_errors.json assumes).
const MeshSize kMesh{100, 162};

std::string readText(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

json readJson(const fs::path& p) { return json::parse(readText(p)); }

std::vector<fs::path> jsonFiles(const fs::path& dir) {
  std::vector<fs::path> out;
  if (!fs::is_directory(dir)) return out;
  for (const auto& e : fs::directory_iterator(dir))
    if (e.path().extension() == ".json") out.push_back(e.path());
  std::sort(out.begin(), out.end());
  return out;
}

std::string gridObj() {
  std::ostringstream o;
  for (int y = 0; y < 10; ++y)
    for (int x = 0; x < 10; ++x) o << "v " << x * 0.1 << ' ' << y * 0.1 << " 0\n";
  for (int y = 0; y < 9; ++y)
    for (int x = 0; x < 9; ++x) {
      const int i = y * 10 + x + 1;  // OBJ indices start at 1
      o << "f " << i << ' ' << i + 1 << ' ' << i + 11 << "\nf " << i << ' ' << i + 11 << ' ' << i + 10 << '\n';
    }
  return o.str();
}

std::string photoPng() {
  Image8 im;
  im.width = im.height = 64;
  im.rgba.resize(64 * 64 * 4);
  for (int j = 0; j < 64; ++j)
    for (int i = 0; i < 64; ++i) {
      uint8_t* p = im.pixel(i, j);
      p[0] = uint8_t(i * 4), p[1] = uint8_t(j * 4), p[2] = 128, p[3] = 255;
    }
  auto png = encodeImage(im);
  if (!png) return {};
  return std::string(png->begin(), png->end());
}

// The edits that build the state the examples are written for: s1 and s2; c3, c4, c5 on s1, c6 on
// s2 (vertices at the grid's corners and edge, a point in the last face; image points on a
// 6-pixel grid).
std::vector<json> baseEdits(const std::string& image) {
  auto constraint = [](const char* s, int v) {
    return json{{"op", "add_constraint"},
                {"sticker", s},
                {"mesh", {{"vertex", v}}},
                {"image", {(v % 10) * 6.0, (v / 10) * 6.0}}};
  };
  return {{{"op", "add_sticker"}, {"image", image}, {"name", "Front label"}},
          {{"op", "add_sticker"}, {"image", image}},
          constraint("s1", 0),
          constraint("s1", 10),
          {{"op", "add_constraint"},
           {"sticker", "s1"},
           {"mesh", {{"face", 161}, {"bary", {0.2, 0.3, 0.5}}}},
           {"image", {52.0, 53.0}}},
          constraint("s2", 5)};
}

SessionState baseState() {
  SessionState s;
  for (const json& e : baseEdits("photo")) {
    auto r = applyEdit(s, e, kMesh);
    EXPECT_TRUE(r.hasValue()) << e.dump() << ": " << r.status().toString();
    if (r) s = r->state;
  }
  return s;
}

Request makeRequest(http::verb method, const std::string& target, std::string body = {},
                    const std::string& type = "application/json") {
  Request req{method, target, 11};
  if (!body.empty()) req.set(http::field::content_type, type);
  req.body() = std::move(body);
  req.prepare_payload();
  return req;
}

bool isUndoRedo(const json& edit) {
  return edit.is_object() && edit.contains("op") && (edit["op"] == "undo" || edit["op"] == "redo");
}

// ---------------------------------------------------------------------------------------------
// Shapes: the example has exactly the keys of the real message, with the same JSON types.

enum class Kind { kNull, kBool, kInteger, kFloat, kString, kArray, kObject };
Kind kindOf(const json& v) {
  if (v.is_null()) return Kind::kNull;
  if (v.is_boolean()) return Kind::kBool;
  if (v.is_number_integer()) return Kind::kInteger;  // signed and unsigned
  if (v.is_number_float()) return Kind::kFloat;
  if (v.is_string()) return Kind::kString;
  if (v.is_array()) return Kind::kArray;
  return Kind::kObject;
}

// Appends the differences between the example and a real message to `out`.
void compareShape(const json& example, const json& real, const std::string& where, std::vector<std::string>& out) {
  const Kind e = kindOf(example), r = kindOf(real);
  // A JSON number written 3 in an example may be a double on the wire (3.0); the other way round
  // (an example 3.0 where the server sends integers) is a wrong example. null stands for an
  // optional value (mask, distanceSum) that this run happened to have.
  const bool compatible = e == r || (e == Kind::kInteger && r == Kind::kFloat) ||
                          (e == Kind::kNull && r != Kind::kArray && r != Kind::kObject) ||
                          (r == Kind::kNull && e != Kind::kArray && e != Kind::kObject);
  if (!compatible) {
    out.push_back(where + ": example " + example.dump().substr(0, 60) + ", server sent " + real.dump().substr(0, 60));
    return;
  }
  if (e == Kind::kObject) {
    for (auto it = example.begin(); it != example.end(); ++it)
      if (!real.contains(it.key())) out.push_back(where + "." + it.key() + ": not sent by the server");
    for (auto it = real.begin(); it != real.end(); ++it) {
      if (!example.contains(it.key())) {
        out.push_back(where + "." + it.key() + ": sent by the server, missing in the example");
        continue;
      }
      compareShape(example[it.key()], it.value(), where + "." + it.key(), out);
    }
  } else if (e == Kind::kArray && !example.empty() && !real.empty()) {
    // Each element of the example has the shape of some element the server sent (arrays may mix
    // shapes: vertex and face points).
    for (size_t i = 0; i < example.size(); ++i) {
      std::vector<std::string> best;
      for (size_t j = 0; j < real.size(); ++j) {
        std::vector<std::string> d;
        compareShape(example[i], real[j], where + "[" + std::to_string(i) + "]", d);
        if (d.empty() || j == 0) best = std::move(d);
        if (best.empty()) break;
      }
      out.insert(out.end(), best.begin(), best.end());
    }
  }
}

std::string shapeDiff(const json& example, const json& real) {
  std::vector<std::string> d;
  compareShape(example, real, "$", d);
  std::string s;
  for (const std::string& x : d) s += "\n  " + x;
  return s;
}

// ---------------------------------------------------------------------------------------------
// A Connection that records what the server sends.

class FakeConnection final : public Connection {
 public:
  FakeConnection(uint64_t id, Request upgrade) : id_(id), upgrade_(std::move(upgrade)) {}
  struct Message {
    std::string payload;
    bool binary;
  };
  void send(std::string payload, bool binary) override {
    std::lock_guard<std::mutex> lock(mu_);
    messages_.push_back({std::move(payload), binary});
    cv_.notify_all();
  }
  void close(std::uint16_t code, std::string reason) override {
    std::lock_guard<std::mutex> lock(mu_);
    closed_ = code;
    close_reason_ = std::move(reason);
  }
  std::uint64_t id() const override { return id_; }
  const tcp::endpoint& remoteEndpoint() const override { return endpoint_; }
  const Request& upgradeRequest() const override { return upgrade_; }
  const std::string& subprotocol() const override { return subprotocol_; }
  bool isOpen() const override { return closed_ == 0; }

  size_t count() {
    std::lock_guard<std::mutex> lock(mu_);
    return messages_.size();
  }
  std::vector<Message> since(size_t from) {
    std::lock_guard<std::mutex> lock(mu_);
    return {messages_.begin() + std::min(from, messages_.size()), messages_.end()};
  }
  // Waits until `pred` holds for the messages, at most `timeout`.
  template <typename Pred, typename Duration = std::chrono::seconds>
  bool waitFor(Pred pred, Duration timeout = std::chrono::seconds(30)) {
    std::unique_lock<std::mutex> lock(mu_);
    return cv_.wait_for(lock, timeout, [&] { return pred(messages_); });
  }

  std::string subprotocol_ = "flexistickers.v1";

 private:
  uint64_t id_;
  Request upgrade_;
  tcp::endpoint endpoint_;
  std::mutex mu_;
  std::condition_variable cv_;
  std::vector<Message> messages_;
  std::uint16_t closed_ = 0;
  std::string close_reason_;
};

struct Header {
  int opcode, format, flags, zero;
  uint64_t revision;
  int width, height;
};
Header readHeader(const std::string& m) {
  auto u8 = [&](int k) { return static_cast<uint8_t>(m[k]); };
  Header h{u8(0), u8(1), u8(2), u8(3), 0, u8(12) | (u8(13) << 8), u8(14) | (u8(15) << 8)};
  for (int k = 0; k < 8; ++k) h.revision |= uint64_t(u8(4 + k)) << (8 * k);
  return h;
}

// ---------------------------------------------------------------------------------------------

TEST(ProtocolExamples, EveryExampleDirectoryHasExamples) {
  EXPECT_FALSE(jsonFiles(kExamples / "edits" / "valid").empty());
  EXPECT_FALSE(jsonFiles(kExamples / "edits" / "invalid").empty());
  EXPECT_FALSE(jsonFiles(kExamples / "ws" / "client").empty());
  EXPECT_FALSE(jsonFiles(kExamples / "ws" / "server").empty());
  // The OpenAPI document the server serves is JSON.
  const json openapi = json::parse(readText(fs::path(FLEXI_PROTOCOL_DIR) / "openapi.json"), nullptr, false);
  ASSERT_FALSE(openapi.is_discarded()) << "protocol/openapi.json is not valid JSON";
  EXPECT_TRUE(openapi.contains("paths"));
}

TEST(ProtocolExamples, ValidEditsApply) {
  const SessionState base = baseState();
  for (const fs::path& f : jsonFiles(kExamples / "edits" / "valid")) {
    const json edit = readJson(f);
    if (isUndoRedo(edit)) continue;  // the session's history, not applyEdit (below, through REST)
    auto r = applyEdit(base, edit, kMesh);
    EXPECT_TRUE(r.hasValue()) << f.filename() << ": " << r.status().toString();
    // Replaying gives the same state (the journal relies on it).
    auto again = applyEdit(base, edit, kMesh);
    if (r && again) {
      EXPECT_EQ(toJson(r->state), toJson(again->state)) << f.filename();
    }
  }
}

TEST(ProtocolExamples, InvalidEditsFailWithTheExpectedError) {
  const SessionState base = baseState();
  const json cases = readJson(kExamples / "edits" / "expected_errors.json")["cases"];
  const std::vector<fs::path> files = jsonFiles(kExamples / "edits" / "invalid");
  EXPECT_EQ(files.size(), cases.size()) << "every invalid example is in expected_errors.json, and only those";
  for (const fs::path& f : files) {
    const std::string name = f.filename().string();
    ASSERT_TRUE(cases.contains(name)) << name << " is not in expected_errors.json";
    const json& expect = cases[name];
    const json edit = json::parse(readText(f), nullptr, false);
    if (edit.is_discarded()) {
      EXPECT_TRUE(expect["schema_rejects"].is_null()) << name;
      continue;
    }
    if (isUndoRedo(edit)) continue;  // LiveSession's rules (below)
    auto r = applyEdit(base, edit, kMesh);
    ASSERT_FALSE(r.hasValue()) << name << " was accepted";
    // The op is known: applyEdit's message is the one REST and the WebSocket pass on.
    if (edit.is_object() && edit.contains("op") && edit["op"].is_string()) {
      EXPECT_NE(r.status().message().find(expect["error"].get<std::string>()), std::string::npos)
          << name << ": \"" << r.status().message() << "\" does not contain \"" << expect["error"].get<std::string>()
          << "\"";
      const Response problem = problemResponse(makeRequest(http::verb::post, "/"), r.status());
      EXPECT_EQ(problem.result_int(), expect["status"].get<unsigned>()) << name;
    }
  }
}

TEST(ProtocolExamples, WebSocketStatesInExamplesRoundTrip) {
  for (const fs::path& f : jsonFiles(kExamples / "ws" / "server")) {
    const json m = readJson(f);
    if (!m.contains("state")) continue;
    auto s = sessionStateFromJson(m["state"]);
    ASSERT_TRUE(s.hasValue()) << f.filename() << ": " << s.status().toString();
    EXPECT_EQ(toJson(*s), m["state"]) << f.filename();
    // Its ids are unique and below next_id.
    std::set<std::string> ids;
    for (const json& st : m["state"]["stickers"]) {
      EXPECT_TRUE(ids.insert(st["id"].get<std::string>()).second) << f.filename();
      for (const json& c : st["constraints"])
        EXPECT_TRUE(ids.insert(c["id"].get<std::string>()).second) << f.filename();
    }
    for (const std::string& id : ids) EXPECT_LT(std::stoll(id.substr(1)), s->next_id) << f.filename() << " " << id;
  }
}

// The CPU renderer, but for one paint after fail_next is set: that one fails as a renderer does
// when its GPU context is lost (what error_painting.json shows), through the session's test seam
// TexturingOptions::make_renderer. A real CPU paint of a valid state cannot fail.
class FailOnceRenderer final : public render::Renderer {
 public:
  FailOnceRenderer(std::unique_ptr<render::Renderer> inner, std::shared_ptr<std::atomic<bool>> fail_next)
      : inner_(std::move(inner)), fail_next_(std::move(fail_next)) {}
  std::string name() const override { return inner_->name(); }
  Status buildDBuffers(std::span<const render::Layer> layers) override { return inner_->buildDBuffers(layers); }
  Expected<std::vector<uint8_t>> visible(int layer, std::span<const float> image_xy,
                                         std::span<const float> depth) override {
    return inner_->visible(layer, image_xy, depth);
  }
  Expected<render::PaintResult> paint(const render::AtlasTarget& target,
                                      std::span<const render::Layer> layers) override {
    if (fail_next_->exchange(false)) return failedPrecondition("renderer: GL context lost (the test's renderer)");
    return inner_->paint(target, layers);
  }

 private:
  std::unique_ptr<render::Renderer> inner_;
  std::shared_ptr<std::atomic<bool>> fail_next_;
};

// A real server (store, manager, Api) in a temp dir, sessions on the grid mesh.
class ProtocolExamplesLive : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("flexi_protocol_examples_" + std::to_string(::getpid()));
    fs::remove_all(dir_);
    auto store = openSqliteStore(dir_.string());
    ASSERT_TRUE(store.hasValue()) << store.status().toString();
    store_ = std::move(store).value();
    ManagerOptions mo;
    mo.texturing.atlas_size = 256;
    mo.texturing.renderer.kind = render::RendererKind::kCpu;
    mo.settle = std::chrono::milliseconds(20);
    mo.texturing.make_renderer =
        [fail = fail_next_paint_](const render::RendererOptions& o) -> Expected<std::unique_ptr<render::Renderer>> {
      FLEXI_ASSIGN_OR_RETURN(std::unique_ptr<render::Renderer> cpu, render::createRenderer(o));
      return std::unique_ptr<render::Renderer>(new FailOnceRenderer(std::move(cpu), fail));
    };
    holding_ = std::make_shared<test::HoldingStore>(store_);
    manager_ = std::make_unique<SessionManager>(holding_, mo);
    ApiOptions ao;
    ao.openapi_path = (fs::path(FLEXI_PROTOCOL_DIR) / "openapi.json").string();
    api_ = std::make_unique<Api>(*manager_, ao);
  }
  void TearDown() override {
    for (auto& c : conns_) api_->webSocketHandler()->onClose(c, CloseInfo{});
    conns_.clear();
    api_.reset();
    manager_.reset();
    store_.reset();
    fs::remove_all(dir_);
  }

  Response call(http::verb method, const std::string& target, std::string body = {},
                const std::string& type = "application/json") {
    return std::get<Response>(api_->handle(makeRequest(method, target, std::move(body), type)));
  }
  json callJson(http::verb method, const std::string& target, const json& body, unsigned expect_status) {
    Response r = call(method, target, body.is_null() ? std::string() : body.dump());
    EXPECT_EQ(r.result_int(), expect_status) << target << " " << body.dump() << ": " << r.body();
    return json::parse(r.body(), nullptr, false);
  }

  // A session in the examples' base state; returns its id and the uploaded photo's asset id.
  std::string newSession(std::string* image = nullptr) {
    Response r = call(http::verb::post, "/v1/sessions?format=obj", gridObj(), "application/octet-stream");
    EXPECT_EQ(r.result_int(), 201u) << r.body();
    const json d = json::parse(r.body(), nullptr, false);
    if (d.is_discarded() || !d.contains("id")) return {};
    const std::string id = d["id"];
    EXPECT_EQ(d["mesh"]["vertices"], kMesh.vertices);
    EXPECT_EQ(d["mesh"]["faces"], kMesh.faces);
    Response up = call(http::verb::post, "/v1/sessions/" + id + "/images", photoPng(), "image/png");
    EXPECT_EQ(up.result_int(), 201u) << up.body();
    const std::string photo = json::parse(up.body())["image"];
    if (image) *image = photo;
    for (const json& e : baseEdits(photo)) callJson(http::verb::post, "/v1/sessions/" + id + "/edits", e, 200);
    return id;
  }

  std::shared_ptr<FakeConnection> join(const std::string& id) {
    Request up = makeRequest(http::verb::get, "/v1/sessions/" + id + "/ws");
    up.set(http::field::sec_websocket_protocol, "flexistickers.v1");
    const UpgradeDecision d = api_->webSocketHandler()->onUpgrade(up);
    EXPECT_TRUE(d.accepted()) << d.body;
    EXPECT_EQ(d.subprotocol, "flexistickers.v1");
    auto c = std::make_shared<FakeConnection>(1000 + conns_.size(), up);
    conns_.push_back(c);
    api_->webSocketHandler()->onOpen(c);
    return c;
  }

  // Sends one text message; returns the text messages that arrived during the call, but for the
  // painter's "frame" messages (they come from the render thread whenever a frame is ready).
  std::vector<json> sendWs(const std::shared_ptr<FakeConnection>& c, const std::string& text) {
    const size_t from = c->count();
    api_->webSocketHandler()->onMessage(c, text, false);
    return textsSince(c, from);
  }
  static std::vector<json> textsSince(const std::shared_ptr<FakeConnection>& c, size_t from) {
    std::vector<json> out;
    for (const auto& m : c->since(from)) {
      if (m.binary) continue;
      json j = json::parse(m.payload);
      if (j.value("op", "") != "frame") out.push_back(std::move(j));
    }
    return out;
  }

  static const json* findOp(const std::vector<json>& ms, const std::string& op) {
    for (const json& m : ms)
      if (m.value("op", "") == op) return &m;
    return nullptr;
  }

  fs::path dir_;
  // Set: the next paint of any session fails (FailOnceRenderer).
  std::shared_ptr<std::atomic<bool>> fail_next_paint_ = std::make_shared<std::atomic<bool>>(false);
  std::shared_ptr<SessionStore> store_;
  std::shared_ptr<test::HoldingStore> holding_;  // store_, with a latch for catching a build
  std::unique_ptr<SessionManager> manager_;
  std::unique_ptr<Api> api_;
  std::vector<std::shared_ptr<FakeConnection>> conns_;
};

TEST_F(ProtocolExamplesLive, ValidEditsThroughRest) {
  const std::string id = newSession();
  ASSERT_FALSE(id.empty());
  const std::string edits = "/v1/sessions/" + id + "/edits";
  const json before = callJson(http::verb::get, "/v1/sessions/" + id, nullptr, 200);
  uint64_t revision = before["revision"];
  auto post = [&](const json& edit) {
    const json r = callJson(http::verb::post, edits, edit, 200);
    EXPECT_EQ(r.value("revision", uint64_t{0}), ++revision) << edit.dump();
    return r;
  };
  for (const fs::path& f : jsonFiles(kExamples / "edits" / "valid")) {
    SCOPED_TRACE(f.filename().string());
    const json edit = readJson(f);
    // Each edit on the base state, then back to it: undo after an edit, redo after "undo",
    // and "redo" after an undo.
    if (edit["op"] == "redo") post({{"op", "undo"}});
    const json r = post(edit);
    if (edit["op"] == "add_sticker" || edit["op"] == "add_constraint") {
      EXPECT_TRUE(r.contains("created"));
    } else {
      EXPECT_FALSE(r.contains("created"));
    }
    if (edit["op"] != "redo") post({{"op", edit["op"] == "undo" ? "redo" : "undo"}});
    EXPECT_EQ(callJson(http::verb::get, "/v1/sessions/" + id, nullptr, 200)["state"], before["state"]);
  }
}

TEST_F(ProtocolExamplesLive, InvalidEditsThroughRestAndWebSocket) {
  const std::string id = newSession();  // edits only: nothing to redo
  ASSERT_FALSE(id.empty());
  const json before = callJson(http::verb::get, "/v1/sessions/" + id, nullptr, 200);
  auto conn = join(id);
  const json cases = readJson(kExamples / "edits" / "expected_errors.json")["cases"];
  for (const fs::path& f : jsonFiles(kExamples / "edits" / "invalid")) {
    const std::string name = f.filename().string();
    SCOPED_TRACE(name);
    ASSERT_TRUE(cases.contains(name));
    const json& expect = cases[name];
    const std::string text = readText(f);
    // REST: an RFC 9457 problem.
    Response r = call(http::verb::post, "/v1/sessions/" + id + "/edits", text);
    EXPECT_EQ(r.result_int(), expect["status"].get<unsigned>()) << r.body();
    EXPECT_EQ(r[http::field::content_type], "application/problem+json");
    const json problem = json::parse(r.body(), nullptr, false);
    ASSERT_TRUE(problem.is_object()) << r.body();
    EXPECT_EQ(problem["status"], r.result_int());
    EXPECT_EQ(problem["type"], "about:blank");
    EXPECT_TRUE(problem["title"].is_string());
    EXPECT_NE(problem["detail"].get<std::string>().find(expect["error"].get<std::string>()), std::string::npos)
        << problem["detail"] << " does not contain " << expect["error"];
    // WebSocket: an error message, and nothing else.
    const std::vector<json> replies = sendWs(conn, text);
    ASSERT_EQ(replies.size(), 1u);
    const json& e = replies[0];
    EXPECT_EQ(e["op"], "error");
    EXPECT_EQ(e["status"], expect.value("ws_status", expect["status"].get<int>()));
    const std::string ws_error = expect.value("ws_error", expect["error"].get<std::string>());
    EXPECT_NE(e["message"].get<std::string>().find(ws_error), std::string::npos)
        << e["message"] << " does not contain " << ws_error;
    EXPECT_FALSE(e.contains("seq"));
  }
  const json after = callJson(http::verb::get, "/v1/sessions/" + id, nullptr, 200);
  EXPECT_EQ(after["revision"], before["revision"]);
  EXPECT_EQ(after["state"], before["state"]);
}

TEST_F(ProtocolExamplesLive, WebSocketMessagesAreWhatTheServerSends) {
  const std::string id = newSession();
  ASSERT_FALSE(id.empty());
  std::map<std::string, json> real;  // example file name -> the server's message of that kind
  auto conn = join(id);
  // hello, then the mesh frame.
  ASSERT_TRUE(conn->waitFor([](auto& ms) { return ms.size() >= 2; }));
  const auto opening = conn->since(0);
  ASSERT_FALSE(opening[0].binary);
  const json hello = json::parse(opening[0].payload);
  ASSERT_EQ(hello["op"], "hello");
  EXPECT_EQ(hello["session"], id);
  real["hello.json"] = hello;
  ASSERT_TRUE(opening[1].binary);
  {
    const Header h = readHeader(opening[1].payload);
    EXPECT_EQ(h.opcode, 2);
    EXPECT_EQ(h.format, 3);
    EXPECT_EQ(h.flags, 0);
    EXPECT_EQ(h.zero, 0);
    EXPECT_EQ(h.revision, hello["revision"].get<uint64_t>());
    EXPECT_EQ(h.width, 0);
    EXPECT_EQ(h.height, 0);
    EXPECT_EQ(opening[1].payload.substr(16, 4), "glTF");
  }
  // GET /v1/sessions/{id} is hello without op and session.
  {
    json described = callJson(http::verb::get, "/v1/sessions/" + id, nullptr, 200);
    json h = hello;
    h.erase("op");
    h.erase("session");
    EXPECT_EQ(described, h);
  }
  // The client examples, in an order where each makes sense; every file of ws/client is here.
  const std::vector<std::string> script = {
      "add_sticker.json", "add_constraint.json",   "move_constraint_drag.json",       "get_mapping.json",
      "ping.json",        "ping_without_seq.json", "update_sticker_without_seq.json", "undo.json",
      "redo.json"};
  {
    std::set<std::string> files;
    for (const fs::path& f : jsonFiles(kExamples / "ws" / "client")) files.insert(f.filename().string());
    EXPECT_EQ(files, std::set<std::string>(script.begin(), script.end()));
  }
  uint64_t last_ack = hello["revision"];
  for (const std::string& name : script) {
    SCOPED_TRACE(name);
    const json msg = readJson(kExamples / "ws" / "client" / name);
    const std::vector<json> replies = sendWs(conn, msg.dump());
    ASSERT_FALSE(replies.empty());
    const json& reply = replies[0];
    ASSERT_NE(reply["op"], "error") << reply.dump();
    if (msg.contains("seq")) {
      EXPECT_EQ(reply["seq"], msg["seq"]);
    } else {
      EXPECT_FALSE(reply.contains("seq"));
    }
    const std::string op = msg["op"];
    if (op == "ping") {
      EXPECT_EQ(reply["op"], "pong");
      EXPECT_EQ(reply["revision"], last_ack);
      if (msg.contains("seq")) real["pong.json"] = reply;
    } else if (op == "get_mapping") {
      EXPECT_EQ(reply["op"], "mapping");
      EXPECT_EQ(reply["sticker"], msg["sticker"]);
      EXPECT_EQ(reply["revision"], last_ack);
      EXPECT_EQ(reply["vertices"].size(), size_t(kMesh.vertices));
      real["mapping.json"] = reply;
      // GET .../mapping is the same without op and seq.
      json m = callJson(http::verb::get, "/v1/sessions/" + id + "/mapping?sticker=s1", nullptr, 200);
      json ws = reply;
      ws.erase("op");
      ws.erase("seq");
      EXPECT_TRUE(shapeDiff(ws, m).empty()) << shapeDiff(ws, m);
      EXPECT_EQ(m["vertices"], reply["vertices"]);
    } else {
      // An edit: ack to the sender (new revision), then the state to every client.
      EXPECT_EQ(reply["op"], "ack");
      EXPECT_EQ(reply["revision"], last_ack + 1);
      last_ack = reply["revision"];
      EXPECT_EQ(reply.contains("created"), op == "add_sticker" || op == "add_constraint");
      if (op == "add_sticker") real["ack_created.json"] = reply;
      if (op == "move_constraint") real["ack.json"] = reply;
      const json* state = findOp(replies, "state");
      ASSERT_NE(state, nullptr);
      EXPECT_EQ((*state)["revision"], reply["revision"]);
      EXPECT_EQ((*state)["by"], conn->id());
      EXPECT_TRUE(sessionStateFromJson((*state)["state"]).hasValue());
      real["state.json"] = *state;
    }
  }
  // An edit with a request id, sent twice (a client resending after a lost ack): the second
  // answer is the first one's, marked repeated; nothing is applied or broadcast again.
  {
    json once = readJson(kExamples / "ws" / "client" / "add_constraint.json");
    once["request"] = "examples.1";
    const std::vector<json> first = sendWs(conn, once.dump());
    ASSERT_FALSE(first.empty());
    ASSERT_EQ(first[0]["op"], "ack") << first[0].dump();
    EXPECT_FALSE(first[0].contains("repeated"));
    EXPECT_EQ(first[0]["revision"], ++last_ack);
    once["seq"] = 99;
    const std::vector<json> second = sendWs(conn, once.dump());
    ASSERT_FALSE(second.empty());
    EXPECT_EQ(second[0]["op"], "ack");
    EXPECT_EQ(second[0]["repeated"], true);
    EXPECT_EQ(second[0]["revision"], first[0]["revision"]);
    EXPECT_EQ(second[0]["created"], first[0]["created"]);
    EXPECT_EQ(second[0]["seq"], 99);
    EXPECT_EQ(findOp(second, "state"), nullptr);
    real["ack_repeated.json"] = second[0];
  }
  // A REST edit reaches the WebSocket client as a state "by": "rest".
  {
    const size_t from = conn->count();
    callJson(http::verb::patch, "/v1/sessions/" + id + "/stickers/s2", {{"name", "Back label"}}, 200);
    const std::vector<json> texts = textsSince(conn, from);
    const json* state = findOp(texts, "state");
    ASSERT_NE(state, nullptr);
    EXPECT_EQ((*state)["by"], "rest");
    EXPECT_EQ((*state)["revision"], ++last_ack);
    real["state_by_rest.json"] = *state;
  }
  // Errors, with and without seq.
  {
    const std::vector<json> e = sendWs(conn, R"({"op": "remove_sticker", "sticker": "s9", "seq": 3})");
    ASSERT_EQ(e.size(), 1u);
    EXPECT_EQ(e[0]["status"], 422);
    EXPECT_EQ(e[0]["seq"], 3);
    real["error.json"] = e[0];
    const std::vector<json> bad_seq = sendWs(conn, R"({"op": "ping", "seq": "x"})");
    ASSERT_EQ(bad_seq.size(), 1u);
    EXPECT_EQ(bad_seq[0]["status"], 400);
    real["error_bad_seq.json"] = bad_seq[0];
  }
  // The painter's error: the renderer fails once (a lost GPU context); every client of the session
  // gets a 500 without seq (it answers no message), and the session carries on.
  {
    const size_t from = conn->count();
    fail_next_paint_->store(true);
    const std::vector<json> r = sendWs(conn, R"({"op": "update_sticker", "sticker": "s2", "name": "Unpaintable"})");
    const json* ack = findOp(r, "ack");
    ASSERT_NE(ack, nullptr) << json(r).dump();
    EXPECT_EQ((*ack)["revision"], ++last_ack);
    ASSERT_TRUE(conn->waitFor([&](auto& ms) {
      for (size_t k = from; k < ms.size(); ++k)
        if (!ms[k].binary && json::parse(ms[k].payload).value("op", "") == "error") return true;
      return false;
    })) << "no error event from the failed paint";
    EXPECT_FALSE(fail_next_paint_->load()) << "the renderer was not asked to paint";
    const std::vector<json> texts = textsSince(conn, from);
    const json* e = findOp(texts, "error");
    ASSERT_NE(e, nullptr);
    EXPECT_EQ((*e)["status"], 500);
    EXPECT_EQ((*e)["message"], "painting failed: renderer: GL context lost (the test's renderer)");
    EXPECT_FALSE(e->contains("seq"));
    real["error_painting.json"] = *e;
  }
  // A preview (a frame painted during a drag: half resolution, JPEG) with a sticker it could not
  // paint: s2 has one constraint, fewer than its mode needs. A drag's frame is a preview when the
  // painter starts it within `settle` of the move; each move that missed is followed by another.
  {
    bool preview = false;
    for (int k = 0; k < 50 && !preview; ++k) {
      const size_t from = conn->count();
      const json move = {{"op", "move_constraint"}, {"sticker", "s1"},     {"constraint", "c3"},
                         {"image", {1.0 + k, 2.0}}, {"drag", "preview"}, {"seq", 100 + k}};
      const std::vector<json> r = sendWs(conn, move.dump());
      const json* ack = findOp(r, "ack");
      ASSERT_NE(ack, nullptr) << json(r).dump();
      EXPECT_EQ((*ack)["revision"], ++last_ack);
      // Its frame (or a later one: the next move) arrives.
      ASSERT_TRUE(conn->waitFor([&](auto& ms) {
        for (size_t j = from; j < ms.size(); ++j)
          if (!ms[j].binary && ms[j].payload.find("\"frame\"") != std::string::npos) {
            const json f = json::parse(ms[j].payload);
            if (f["op"] == "frame" && f["revision"] == last_ack) {
              preview = f["preview"] == true;
              return true;
            }
          }
        return false;
      })) << "no frame of revision " << last_ack;
    }
    ASSERT_TRUE(preview) << "50 drag moves, and every frame was painted at full resolution";
  }
  // Frames: each binary atlas frame is followed by its "frame" message; the newest revision is
  // painted at full resolution once edits settle. The last edit comes after the settle time, so
  // that its frame is a full one whatever the timing of the drag above.
  std::this_thread::sleep_for(3 * manager_->options().settle);
  {
    const std::vector<json> r = sendWs(conn, R"({"op": "update_sticker", "sticker": "s2", "name": "Settled"})");
    ASSERT_FALSE(r.empty());
    ASSERT_EQ(r[0]["op"], "ack");
    EXPECT_EQ(r[0]["revision"], ++last_ack);
  }
  ASSERT_TRUE(conn->waitFor([&](auto& ms) {
    for (const auto& m : ms)
      if (!m.binary && m.payload.find("\"frame\"") != std::string::npos) {
        const json f = json::parse(m.payload);
        if (f["op"] == "frame" && f["revision"] == last_ack && f["preview"] == false) return true;
      }
    return false;
  })) << "no full-resolution frame of revision "
      << last_ack << ":" << [&] {
           std::string seen;
           for (const auto& m : conn->since(0))
             seen += m.binary ? " [binary rev " + std::to_string(readHeader(m.payload).revision) + "]"
                              : " " + m.payload.substr(0, 90);
           return seen;
         }();
  {
    const auto all = conn->since(0);
    uint64_t last_frame = 0;
    for (size_t k = 2; k < all.size(); ++k) {
      if (!all[k].binary) continue;
      const Header h = readHeader(all[k].payload);
      EXPECT_EQ(h.opcode, 1);
      EXPECT_EQ(h.zero, 0);
      EXPECT_GE(h.revision, last_frame) << "a frame older than the one before it";
      last_frame = h.revision;
      const bool preview = h.flags & 1;
      EXPECT_EQ(h.flags & ~1, 0);
      EXPECT_EQ(h.format, preview ? 2 : 1);  // JPEG previews, PNG full frames
      EXPECT_EQ(h.width, preview ? 128 : 256);
      EXPECT_EQ(h.height, h.width);
      if (preview) {
        EXPECT_EQ(all[k].payload.substr(16, 2), "\xff\xd8");  // JPEG
      } else {
        EXPECT_EQ(all[k].payload.substr(17, 3), "PNG");
      }
      // The next text message from the painter is this frame's.
      bool found = false;
      for (size_t j = k + 1; j < all.size() && !found; ++j) {
        if (all[j].binary) break;
        const json t = json::parse(all[j].payload);
        if (t["op"] != "frame") continue;
        found = true;
        EXPECT_EQ(t["revision"], h.revision);
        EXPECT_EQ(t["preview"], preview);
        if (!preview) {
          real["frame.json"] = t;
        } else if (!t["unpainted"].empty()) {
          real["frame_preview_unpainted.json"] = t;
        }
      }
      EXPECT_TRUE(found) << "binary frame " << h.revision << " without its frame message";
    }
  }
  // Nothing to undo, on a fresh session.
  {
    Response r = call(http::verb::post, "/v1/sessions?format=obj", gridObj(), "application/octet-stream");
    ASSERT_EQ(r.result_int(), 201u);
    auto fresh = join(json::parse(r.body())["id"]);
    const std::vector<json> e = sendWs(fresh, R"({"op": "undo", "seq": 4})");
    ASSERT_EQ(e.size(), 1u);
    EXPECT_EQ(e[0]["status"], 409);
    real["error_nothing_to_undo.json"] = e[0];
  }
  // progress: joining a session created with ?async=1 while it is being built (held where it
  // stores its mesh, after the engine's setup), then its end and the usual opening.
  {
    holding_->arm();
    struct Release {
      test::HoldingStore& s;
      ~Release() { s.release(); }  // also when an assertion returns early
    } release{*holding_};
    Response r = call(http::verb::post, "/v1/sessions?async=1&format=obj", gridObj(), "application/octet-stream");
    ASSERT_EQ(r.result_int(), 202u) << r.body();
    const std::string async_id = json::parse(r.body())["id"];
    ASSERT_TRUE(holding_->waitHeld(std::chrono::seconds(30))) << "the build never reached the store";
    auto c = join(async_id);
    ASSERT_TRUE(c->waitFor([](auto& ms) { return ms.size() >= 1; }));
    const json building = json::parse(c->since(0)[0].payload);
    EXPECT_EQ(building["op"], "progress");
    EXPECT_EQ(building["stage"], "painter");
    EXPECT_EQ(building["fraction"], 1.0);
    EXPECT_EQ(c->count(), 1u) << "more than progress before the session is built";
    real["progress.json"] = building;
    holding_->release();
    ASSERT_TRUE(c->waitFor([](auto& ms) {
      for (const auto& m : ms)
        if (!m.binary && json::parse(m.payload).value("op", "") == "hello") return true;
      return false;
    })) << "no hello once the build ended";
    const auto all = c->since(0);
    ASSERT_GE(all.size(), 3u);
    const json done = json::parse(all[1].payload);
    EXPECT_EQ(done["op"], "progress");
    EXPECT_EQ(done["stage"], "ready");
    EXPECT_EQ(json::parse(all[2].payload)["op"], "hello");  // then the usual opening
  }
  // Every server example has the shape of what the server sent.
  for (const fs::path& f : jsonFiles(kExamples / "ws" / "server")) {
    const std::string name = f.filename().string();
    SCOPED_TRACE(name);
    ASSERT_TRUE(real.count(name)) << "no server message captured for " << name << " (add it to this test)";
    const json example = readJson(f);
    EXPECT_EQ(example["op"], real[name]["op"]);
    const std::string diff = shapeDiff(example, real[name]);
    EXPECT_TRUE(diff.empty()) << "example vs the server's " << real[name].dump().substr(0, 300) << diff;
  }
  // /v1/openapi.json is the file.
  {
    Response r = call(http::verb::get, "/v1/openapi.json");
    EXPECT_EQ(r.result_int(), 200u);
    EXPECT_EQ(r[http::field::content_type], "application/json");
    EXPECT_EQ(json::parse(r.body(), nullptr, false), readJson(fs::path(FLEXI_PROTOCOL_DIR) / "openapi.json"));
  }
}

}  // namespace
}  // namespace flexi::server
