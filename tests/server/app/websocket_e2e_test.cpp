// The WebSocket protocol flexistickers.v1 end to end over real sockets on 127.0.0.1, with a Beast
// client and a Node `ws` client (tests/server/app/ws_client.mjs): join (hello, the Draco mesh
// frame, which Debian's draco_decoder decodes, the first atlas frame), edits acknowledged with
// increasing revisions and broadcast to every client of the session, atlas frames that follow the
// revisions, a drag coalesced into fewer frames ending with a full-resolution one, bad messages
// answered with errors on a connection that stays usable, unknown sessions refused at the upgrade.
#include <gtest/gtest.h>

#include "tests/server/app/e2e_test_util.h"

namespace flexi::server::e2e {
namespace {

using Msg = SessionWs::Msg;

bool isAtlas(const Msg& m) { return m.binary && m.h.opcode == 1; }
bool isFullAtlas(const Msg& m, uint64_t revision) {
  return isAtlas(m) && (m.h.flags & 1) == 0 && m.h.revision == revision;
}
bool isOp(const Msg& m, const std::string& op) { return !m.binary && m.j.is_object() && m.j.value("op", "") == op; }
bool isOpSeq(const Msg& m, const std::string& op, int seq) { return isOp(m, op) && m.j.value("seq", -1) == seq; }

// The atlas frames of a log, in order: revisions never decrease.
::testing::AssertionResult atlasRevisionsNonDecreasing(const std::deque<Msg>& log) {
  uint64_t last = 0;
  for (const Msg& m : log)
    if (isAtlas(m)) {
      if (m.h.revision < last)
        return ::testing::AssertionFailure() << "atlas frame revision " << m.h.revision << " after " << last;
      last = m.h.revision;
    }
  return ::testing::AssertionSuccess();
}

// Joins: hello, the mesh frame and the first atlas frame (full resolution, current revision).
void join(SessionWs& ws, std::uint16_t port, const RestSession& s) {
  ASSERT_FALSE(ws.connect(port, s.id)) << "WebSocket connect failed";
  EXPECT_EQ(ws.ws.handshake_response[http::field::sec_websocket_protocol], "flexistickers.v1");
  const Msg* hello = ws.readOp("hello");
  ASSERT_NE(hello, nullptr) << ws.last_error.message();
  EXPECT_EQ(hello->j["revision"], s.revision);
  ASSERT_NE(ws.readUntil([&](const Msg& m) { return isFullAtlas(m, s.revision); }), nullptr)
      << "no first atlas frame: " << ws.last_error.message();
}

class WebSocketE2E : public ::testing::Test {
 protected:
  void SetUp() override { ASSERT_NO_FATAL_FAILURE(createRestSession(f_.port(), &s_, 8)); }

  ServerFixture f_;
  RestSession s_;
};

TEST_F(WebSocketE2E, JoinGetsHelloDracoMeshAndAtlas) {
  SessionWs ws;
  ASSERT_FALSE(ws.connect(f_.port(), s_.id));
  EXPECT_EQ(ws.ws.handshake_response[http::field::sec_websocket_protocol], "flexistickers.v1");
  // 1. hello: the session's state and revision.
  const Msg* hello = ws.readUntil([](const Msg&) { return true; });
  ASSERT_NE(hello, nullptr) << ws.last_error.message();
  ASSERT_TRUE(isOp(*hello, "hello")) << hello->data.substr(0, 200);
  EXPECT_EQ(hello->j["session"], s_.id);
  EXPECT_EQ(hello->j["revision"], s_.revision);
  ASSERT_EQ(hello->j["state"]["stickers"].size(), 1u);
  EXPECT_EQ(hello->j["state"]["stickers"][0]["constraints"].size(), 8u);
  EXPECT_EQ(hello->j["atlas"]["width"], 256);
  // 2. the mesh: a GLB with Draco that the engine and Debian's draco_decoder both read.
  const Msg* mesh = ws.readUntil([](const Msg&) { return true; });
  ASSERT_NE(mesh, nullptr) << ws.last_error.message();
  ASSERT_TRUE(mesh->binary) << mesh->data.substr(0, 200);
  EXPECT_EQ(mesh->h.opcode, 2);
  EXPECT_EQ(mesh->h.format, 3);
  EXPECT_EQ(mesh->h.revision, s_.revision);
  EXPECT_EQ(mesh->h.width, 0);
  EXPECT_EQ(mesh->h.height, 0);
  const std::string glb = mesh->data.substr(16);
  ASSERT_EQ(glb.substr(0, 4), "glTF");
  const int faces = sceneData().scene.model.numFaces();
  auto read = readMeshFromMemory(glb, "glb");
  ASSERT_TRUE(read) << read.status().toString();
  EXPECT_EQ(read->numFaces(), faces);
  EXPECT_GT(read->uvs.rows(), 0) << "the mesh frame has no atlas UVs";
  EXPECT_GT(read->normals.rows(), 0) << "the mesh frame has no normals";
  const std::string drc = dracoBuffer(parseGlb(glb));
  ASSERT_FALSE(drc.empty()) << "the mesh frame is not Draco-compressed";
  EXPECT_EQ(drc.substr(0, 5), "DRACO");  // Debian's draco_decoder reads it: MeshFrameDecodesWithDracoDecoder
  // 3. the atlas: a PNG of the current revision at full resolution.
  const Msg* atlas = ws.readUntil(isAtlas);
  ASSERT_NE(atlas, nullptr) << ws.last_error.message();
  EXPECT_EQ(atlas->h.format, 1);
  EXPECT_EQ(atlas->h.flags & 1, 0);
  EXPECT_EQ(atlas->h.revision, s_.revision);
  EXPECT_EQ(atlas->h.width, 256);
  EXPECT_EQ(atlas->h.height, 256);
  const LinearImage png = decodeImage(std::string_view(atlas->data).substr(16), "frame.png");
  EXPECT_EQ(png.width, 256);
  EXPECT_EQ(png.height, 256);
  EXPECT_GT(alphaShare(png), 0.05);
  // Its companion text message.
  const Msg* frame = ws.readOp("frame");
  ASSERT_NE(frame, nullptr);
  EXPECT_EQ(frame->j["revision"], s_.revision);
  EXPECT_GT(frame->j.value("painted_texels", 0), 0);
  EXPECT_FALSE(ws.ws.close());
}

// The mesh frame's Draco bitstream decodes with Debian's draco_decoder to the mesh's faces. Skips
// without draco_decoder (ctest's tools.installed fails then).
TEST_F(WebSocketE2E, MeshFrameDecodesWithDracoDecoder) {
  if (const std::string missing = flexi::test::missingDracoDecoder(); !missing.empty()) GTEST_SKIP() << missing;
  SessionWs ws;
  ASSERT_FALSE(ws.connect(f_.port(), s_.id));
  ASSERT_NE(ws.readOp("hello"), nullptr) << ws.last_error.message();
  const Msg* mesh = ws.readUntil([](const Msg& m) { return m.binary && m.h.opcode == 2; });
  ASSERT_NE(mesh, nullptr) << ws.last_error.message();
  const std::string drc = dracoBuffer(parseGlb(std::string_view(mesh->data).substr(16)));
  ASSERT_FALSE(drc.empty()) << "the mesh frame is not Draco-compressed";
  const TempDir dir("ws_mesh");
  std::string output;
  EXPECT_EQ(dracoDecodedFaces(drc, dir.path(), &output), sceneData().scene.model.numFaces()) << output;
  EXPECT_FALSE(ws.ws.close());
}

TEST_F(WebSocketE2E, EditsAreAckedBroadcastAndPainted) {
  SessionWs ws;
  ASSERT_NO_FATAL_FAILURE(join(ws, f_.port(), s_));
  uint64_t revision = s_.revision;
  auto expectAck = [&](int seq) -> json {
    const Msg* ack = ws.readUntil([&](const Msg& m) { return isOpSeq(m, "ack", seq) || isOp(m, "error"); });
    if (ack == nullptr) {
      ADD_FAILURE() << "no ack for seq " << seq << ": " << ws.last_error.message();
      return {};
    }
    EXPECT_TRUE(isOp(*ack, "ack")) << ack->data;
    EXPECT_EQ(ack->j["revision"], revision + 1) << ack->data;
    revision = ack->j.value("revision", revision);
    const Msg* state = ws.readUntil([&](const Msg& m) { return isOp(m, "state") && m.j["revision"] == revision; });
    EXPECT_NE(state, nullptr) << "no state broadcast for revision " << revision;
    return state ? state->j["state"] : json();
  };
  json add = constraintBody(9);
  add["op"] = "add_constraint";
  add["sticker"] = "s1";
  add["seq"] = 1;
  ASSERT_FALSE(ws.send(add));
  const Msg* ack1 = ws.readUntil([](const Msg& m) { return isOpSeq(m, "ack", 1); });
  ASSERT_NE(ack1, nullptr);
  const std::string created = ack1->j.value("created", "");
  ASSERT_FALSE(created.empty()) << ack1->data;
  EXPECT_EQ(ack1->j["revision"], revision + 1);
  revision += 1;
  ASSERT_NE(ws.readUntil([&](const Msg& m) { return isOp(m, "state") && m.j["revision"] == revision; }), nullptr);

  // Move it on the mesh (a new distance column), then in the image.
  ASSERT_FALSE(ws.send({{"op", "move_constraint"},
                        {"sticker", "s1"},
                        {"constraint", created},
                        {"mesh", {{"vertex", sceneData().scene.constraints[10].mesh.vertex}}},
                        {"seq", 2}}));
  json state = expectAck(2);
  ASSERT_FALSE(ws.send({{"op", "move_constraint"},
                        {"sticker", "s1"},
                        {"constraint", created},
                        {"image", constraintBody(10)["image"]},
                        {"seq", 3}}));
  state = expectAck(3);
  bool found = false;
  for (const json& c : state["stickers"][0]["constraints"])
    if (c["id"] == created) {
      found = true;
      EXPECT_EQ(c["image"], constraintBody(10)["image"]);
      EXPECT_EQ(c["mesh"]["vertex"], sceneData().scene.constraints[10].mesh.vertex);
    }
  EXPECT_TRUE(found) << state.dump();
  // Delete, undo (it comes back), a sticker update.
  ASSERT_FALSE(ws.send({{"op", "delete_constraint"}, {"sticker", "s1"}, {"constraint", created}, {"seq", 4}}));
  state = expectAck(4);
  EXPECT_EQ(state["stickers"][0]["constraints"].size(), 8u);
  ASSERT_FALSE(ws.send({{"op", "undo"}, {"seq", 5}}));
  state = expectAck(5);
  EXPECT_EQ(state["stickers"][0]["constraints"].size(), 9u);
  ASSERT_FALSE(ws.send({{"op", "update_sticker"}, {"sticker", "s1"}, {"mode", "similarity"}, {"seq", 6}}));
  state = expectAck(6);
  EXPECT_EQ(state["stickers"][0]["mode"], "similarity");
  EXPECT_EQ(revision, s_.revision + 6);

  // Frames follow: the last full-resolution one shows the last edit.
  const Msg* last = ws.readUntil([&](const Msg& m) { return isFullAtlas(m, revision); });
  ASSERT_NE(last, nullptr) << "no full-resolution frame of revision " << revision;
  EXPECT_EQ(last->h.width, 256);
  EXPECT_EQ(decodeImage(std::string_view(last->data).substr(16), "frame.png").width, 256);
  EXPECT_TRUE(atlasRevisionsNonDecreasing(ws.log));
  // REST agrees.
  const HttpRes res = httpCall(f_.port(), http::verb::get, "/v1/sessions/" + s_.id);
  EXPECT_EQ(jsonBody(res)["revision"], revision);
  EXPECT_EQ(jsonBody(res)["state"], state);
  EXPECT_FALSE(ws.ws.close());
}

TEST_F(WebSocketE2E, DragIsCoalescedAndSettlesAtFullResolution) {
  SessionWs ws;
  ASSERT_NO_FATAL_FAILURE(join(ws, f_.port(), s_));
  const size_t before = ws.log.size();
  const std::string cid = s_.constraints[2];
  const json start = constraintBody(2)["image"];
  const int moves = 20;
  const auto t0 = std::chrono::steady_clock::now();
  for (int k = 1; k <= moves; ++k) {
    ASSERT_FALSE(ws.send({{"op", "move_constraint"},
                          {"sticker", "s1"},
                          {"constraint", cid},
                          {"image", {start[0].get<double>() + 0.75 * k, start[1].get<double>() - 0.5 * k}},
                          {"seq", 100 + k}}));
  }
  const uint64_t final_revision = s_.revision + moves;
  int acks = 0;
  const Msg* settled = ws.readUntil([&](const Msg& m) {
    if (isOp(m, "ack")) ++acks;
    return acks == moves && isFullAtlas(m, final_revision);
  });
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  ASSERT_NE(settled, nullptr) << "no full-resolution frame of revision " << final_revision << " after " << acks
                              << " acks: " << ws.last_error.message();
  // Acks in order, one revision each.
  int expect_seq = 101;
  uint64_t expect_rev = s_.revision + 1;
  int frames = 0, previews = 0, stale_after_last_ack = 0;
  uint64_t last_preview = 0;
  bool last_acked = false;
  for (size_t i = before; i < ws.log.size(); ++i) {
    const Msg& m = ws.log[i];
    if (isOp(m, "ack")) {
      EXPECT_EQ(m.j["seq"], expect_seq++);
      EXPECT_EQ(m.j["revision"], expect_rev++);
      last_acked = m.j["seq"] == 100 + moves;
    }
    if (last_acked && isAtlas(m) && m.h.revision < final_revision) ++stale_after_last_ack;
    EXPECT_FALSE(isOp(m, "error")) << m.data;
    if (!isAtlas(m)) continue;
    ++frames;
    if (m.h.flags & 1) {
      ++previews;
      EXPECT_EQ(m.h.width, 128) << "preview frames are half resolution";
      EXPECT_EQ(m.h.format, 2) << "preview frames are JPEG";
      EXPECT_EQ(std::string_view(m.data).substr(16, 3), "\xFF\xD8\xFF");
      EXPECT_GT(m.h.revision, last_preview) << "two previews of one revision: not coalesced";
      last_preview = m.h.revision;
    } else {
      EXPECT_EQ(m.h.width, 256);
      EXPECT_EQ(m.h.format, 1) << "full frames are PNG";
    }
  }
  std::printf(
      "[ e2e ] drag: %d edits -> %d frames (%d previews, %d older than the last edit after its ack) in %.3f s, "
      "settled at revision %llu\n",
      moves, frames, previews, stale_after_last_ack, seconds, static_cast<unsigned long long>(final_revision));
  EXPECT_GE(previews, 1) << "no half-resolution frame during the drag";
  // Coalescing: at most one frame per revision plus the settle frame; and no backlog: once the
  // last edit is acknowledged, at most the paint then in flight shows an older revision.
  EXPECT_LE(frames, moves + 1);
  EXPECT_LE(stale_after_last_ack, 1) << "the painter works through a backlog of old revisions";
  EXPECT_TRUE(atlasRevisionsNonDecreasing(ws.log));
  // Nothing more after the settle frame (the final revision is painted once at full size).
  const Msg* extra = ws.readUntil(isAtlas, 600ms);
  EXPECT_EQ(extra, nullptr) << "an extra frame after settling, revision " << (extra ? extra->h.revision : 0);
}

// A drag slower than the settle time (a user dragging at 10 edits/s against a 40 ms settle here;
// 5 edits/s against the default 150 ms in the load runs) counts as one drag: the settle window
// stretches to 1.5 times the interval between its edits, so it gets previews and one full frame
// at the end, not a full frame after every edit. Control: with max_settle = settle (no stretch)
// the same drag gets a full frame between most of its edits, which is what the count would show
// if the stretch broke.
TEST(WebSocketDragSettle, ASlowDragGetsPreviewsAndOneFullFrameAtTheEnd) {
  auto fullFramesDuringTheDrag = [](std::chrono::milliseconds max_settle, int* previews) -> int {
    FixtureOptions fo;
    fo.manager = [max_settle](ManagerOptions& mo) {
      mo.settle = std::chrono::milliseconds(40);
      mo.max_settle = max_settle;
    };
    ServerFixture f(fo);
    RestSession s;
    createRestSession(f.port(), &s, 8);
    SessionWs ws;
    join(ws, f.port(), s);
    if (::testing::Test::HasFatalFailure()) return -1;
    const size_t before = ws.log.size();
    const json start = constraintBody(2)["image"];
    const int moves = 12;
    for (int k = 1; k <= moves; ++k) {
      EXPECT_FALSE(ws.send({{"op", "move_constraint"},
                            {"sticker", "s1"},
                            {"constraint", s.constraints[2]},
                            {"image", {start[0].get<double>() + 0.75 * k, start[1].get<double>() - 0.5 * k}},
                            {"seq", k}}));
      std::this_thread::sleep_for(100ms);
    }
    const uint64_t final_revision = s.revision + moves;
    EXPECT_NE(ws.readUntil([&](const Msg& m) { return isFullAtlas(m, final_revision); }), nullptr)
        << "no full frame of the drag's last revision " << final_revision;
    int fulls = 0;
    *previews = 0;
    for (size_t i = before; i < ws.log.size(); ++i) {
      const Msg& m = ws.log[i];
      if (!isAtlas(m)) continue;
      if (m.h.flags & 1)
        ++*previews;
      else if (m.h.revision < final_revision)
        ++fulls;
    }
    return fulls;
  };
  int previews = 0, fixed_previews = 0;
  const int stretched = fullFramesDuringTheDrag(std::chrono::milliseconds(1000), &previews);
  const int fixed = fullFramesDuringTheDrag(std::chrono::milliseconds(40), &fixed_previews);
  std::printf("[ e2e ] 12 edits 100 ms apart, settle 40 ms: %d full frames before the last edit with the stretch "
              "(%d previews), %d without (%d previews)\n",
              stretched, previews, fixed, fixed_previews);
  EXPECT_GE(previews, 6) << "the drag's edits are shown as previews";
  // The first gap of a drag is unknown (settle applies), and a loaded machine may delay a send
  // past 1.5 intervals now and then: a few are allowed. Without the stretch nearly every edit
  // settles (11 gaps of 100 ms > 40 ms).
  EXPECT_LE(stretched, 3);
  EXPECT_GE(fixed, 6) << "control: with the window fixed at 40 ms the drag should settle between its edits";
}

TEST_F(WebSocketE2E, SecondClientSeesTheFirstClientsEdits) {
  SessionWs a, b;
  ASSERT_NO_FATAL_FAILURE(join(a, f_.port(), s_));
  ASSERT_NO_FATAL_FAILURE(join(b, f_.port(), s_));
  json add = constraintBody(11);
  add["op"] = "add_constraint";
  add["sticker"] = "s1";
  add["seq"] = 7;
  ASSERT_FALSE(a.send(add));
  const Msg* ack = a.readUntil([](const Msg& m) { return isOpSeq(m, "ack", 7); });
  ASSERT_NE(ack, nullptr);
  const uint64_t rev = ack->j["revision"];
  EXPECT_EQ(rev, s_.revision + 1);
  const Msg* seen = b.readUntil([&](const Msg& m) { return isOp(m, "state") && m.j["revision"] == rev; });
  ASSERT_NE(seen, nullptr) << "client B did not see client A's edit";
  EXPECT_TRUE(seen->j["by"].is_number()) << seen->data;
  EXPECT_EQ(seen->j["state"]["stickers"][0]["constraints"].size(), 9u);
  for (const Msg& m : b.log) EXPECT_FALSE(isOp(m, "ack")) << "B got A's ack";
  ASSERT_NE(b.readUntil([&](const Msg& m) { return isFullAtlas(m, rev); }), nullptr);
  // A REST edit reaches both, "by": "rest".
  const HttpRes res = httpCall(f_.port(), http::verb::post, "/v1/sessions/" + s_.id + "/undo");
  ASSERT_EQ(res.result_int(), 200u) << describe(res);
  for (SessionWs* ws : {&a, &b}) {
    const Msg* st = ws->readUntil([&](const Msg& m) { return isOp(m, "state") && m.j["revision"] == rev + 1; });
    ASSERT_NE(st, nullptr);
    EXPECT_EQ(st->j["by"], "rest");
    EXPECT_EQ(st->j["state"]["stickers"][0]["constraints"].size(), 8u);
  }
  // One client leaving does not disturb the other.
  EXPECT_FALSE(a.ws.close());
  ASSERT_FALSE(b.send({{"op", "ping"}, {"seq", 1}}));
  const Msg* pong = b.readUntil([](const Msg& m) { return isOpSeq(m, "pong", 1); });
  ASSERT_NE(pong, nullptr);
  EXPECT_EQ(pong->j["revision"], rev + 1);
}

TEST_F(WebSocketE2E, BadMessagesGetErrorsAndTheConnectionStaysUsable) {
  SessionWs ws;
  ASSERT_NO_FATAL_FAILURE(join(ws, f_.port(), s_));
  struct Case {
    const char* name;
    std::string payload;
    bool binary;
    int status;
    int seq;                   // expected in the error, -1: none
    const char* message_part;  // the error names the problem
  };
  const int vertices = sceneData().scene.model.numVertices();
  const std::vector<Case> cases = {
      {"not JSON", "{\"op\": \"add_constraint\", ", false, 400, -1, "JSON"},
      {"not an object", "[1, 2, 3]", false, 400, -1, "JSON object"},
      {"binary", std::string("\x01\x02\x03\x04", 4), true, 400, -1, "binary"},
      {"no op", R"({"seq": 3})", false, 400, 3, "op"},
      {"bad seq", R"({"op": "ping", "seq": "x"})", false, 400, -1, "seq"},
      {"unknown op", R"({"op": "warp_drive", "seq": 4})", false, 422, 4, "warp_drive"},
      {"unknown sticker",
       json{{"op", "add_constraint"}, {"sticker", "s42"}, {"mesh", {{"vertex", 1}}}, {"image", {1, 2}}, {"seq", 5}}
           .dump(),
       false, 422, 5, "s42"},
      {"vertex out of range",
       json{
           {"op", "add_constraint"}, {"sticker", "s1"}, {"mesh", {{"vertex", vertices}}}, {"image", {1, 2}}, {"seq", 6}}
           .dump(),
       false, 422, 6, "vertex"},
      {"bad bary",
       json{{"op", "add_constraint"},
            {"sticker", "s1"},
            {"mesh", {{"face", 0}, {"bary", {0.5, 0.5}}}},
            {"image", {1, 2}},
            {"seq", 7}}
           .dump(),
       false, 422, 7, "bary"},
      {"unknown constraint",
       json{{"op", "move_constraint"}, {"sticker", "s1"}, {"constraint", "c999"}, {"image", {1, 2}}, {"seq", 8}}.dump(),
       false, 422, 8, "c999"},
      {"wrong type", json{{"op", "update_sticker"}, {"sticker", "s1"}, {"mode", 17}, {"seq", 9}}.dump(), false, 422, 9,
       "mode"},
      {"mapping of an unknown sticker", R"({"op": "get_mapping", "sticker": "s9", "seq": 11})", false, 404, 11, "s9"},
      {"nothing to redo", R"({"op": "redo", "seq": 12})", false, 409, 12, "redo"},
  };
  int ping = 1000;
  for (const Case& c : cases) {
    SCOPED_TRACE(c.name);
    ASSERT_FALSE(ws.ws.write(c.payload, c.binary)) << "write failed";
    const Msg* error = ws.readUntil([](const Msg& m) { return isOp(m, "error") || isOp(m, "ack"); });
    ASSERT_NE(error, nullptr) << "no answer: " << ws.last_error.message();
    ASSERT_TRUE(isOp(*error, "error")) << error->data;
    EXPECT_EQ(error->j["status"], c.status) << error->data;
    if (c.seq >= 0) {
      EXPECT_EQ(error->j.value("seq", -1), c.seq) << error->data;
    }
    EXPECT_NE(error->j.value("message", "").find(c.message_part), std::string::npos) << error->data;
    // Still usable, nothing changed.
    ++ping;
    ASSERT_FALSE(ws.send({{"op", "ping"}, {"seq", ping}}));
    const Msg* pong = ws.readUntil([&](const Msg& m) { return isOpSeq(m, "pong", ping); });
    ASSERT_NE(pong, nullptr) << "the connection died after a bad message: " << ws.last_error.message();
    EXPECT_EQ(pong->j["revision"], s_.revision);
  }
  // A good edit after all that.
  ASSERT_FALSE(ws.send({{"op", "undo"}, {"seq", 99}}));
  const Msg* ack = ws.readUntil([](const Msg& m) { return isOpSeq(m, "ack", 99); });
  ASSERT_NE(ack, nullptr);
  EXPECT_EQ(ack->j["revision"], s_.revision + 1);
}

TEST_F(WebSocketE2E, UpgradesToUnknownSessionsAreRefused) {
  struct Case {
    std::string target, subprotocols;
    unsigned status;
  };
  const std::vector<Case> cases = {
      {"/v1/sessions/0123456789abcdef0123456789abcdef/ws", "flexistickers.v1", 404},
      {"/v1/sessions/not-a-session/ws", "flexistickers.v1", 404},
      {"/v1/sessions/" + s_.id + "/nope", "flexistickers.v1", 404},
      {"/v1/ws", "flexistickers.v1", 404},
      {"/v1/sessions/" + s_.id + "/ws", "chat.v2", 400},  // offers subprotocols, not ours
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.target + " " + c.subprotocols);
    server::test::WsClient ws;
    const auto ec = ws.connect(f_.port(), c.target, c.subprotocols);
    EXPECT_EQ(ec, boost::beast::websocket::error::upgrade_declined) << ec.message();
    EXPECT_EQ(ws.handshake_response.result_int(), c.status);
  }
  // And the server carries on.
  SessionWs ok;
  ASSERT_NO_FATAL_FAILURE(join(ok, f_.port(), s_));
}

// The Node `ws` client (tests/server/app/ws_client.mjs): join, one edit, its ack, state and frame.
TEST_F(WebSocketE2E, NodeWsClientJoinsAndEdits) {
  const std::filesystem::path node = FLEXI_NODE_EXECUTABLE;
  const std::filesystem::path dir = std::filesystem::path(FLEXI_TEST_FIXTURES_DIR) / "server" / "app";
  if (node.empty() || !std::filesystem::exists(node)) GTEST_SKIP() << "node not found";
  if (!std::filesystem::exists(dir / "node_modules" / "ws" / "package.json"))
    GTEST_SKIP() << "the npm ws package is not installed: run `npm ci --prefix tests/server/app`";
  const std::string url = "ws://127.0.0.1:" + std::to_string(f_.port()) + "/v1/sessions/" + s_.id + "/ws";
  std::string output;
  const auto t0 = std::chrono::steady_clock::now();
  const int rc =
      runCommand(shellQuote(node.string()) + " " + shellQuote((dir / "ws_client.mjs").string()) + " " + shellQuote(url),
                 &output, 15);
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (rc == 77) GTEST_SKIP() << output;
  ASSERT_EQ(rc, 0) << output;
  std::printf("[ e2e ] node ws client (%.2f s): %s", seconds, output.c_str());
  const json summary = json::parse(output.substr(output.rfind('{')), nullptr, false);
  ASSERT_TRUE(summary.is_object()) << output;
  EXPECT_EQ(summary["joined_revision"], s_.revision);
  EXPECT_EQ(summary["revision"], s_.revision + 1);
  // The server saw the edit.
  const HttpRes res = httpCall(f_.port(), http::verb::get, "/v1/sessions/" + s_.id);
  EXPECT_EQ(jsonBody(res)["revision"], s_.revision + 1);
}

}  // namespace
}  // namespace flexi::server::e2e
