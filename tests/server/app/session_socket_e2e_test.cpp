// The WebSocket protocol's promises under concurrency (issue 15): `state` messages arrive in
// revision order, each with exactly its revision's state, whoever edits (WebSocket or REST); and
// clients joining a session that is still being built hold no worker.
#include <gtest/gtest.h>

#include "core/mesh/primitives.h"
#include "core/io/obj_writer.h"
#include "server/app/session_state_json.h"
#include "tests/server/app/e2e_test_util.h"

namespace flexi::server::e2e {
namespace {

TEST(SessionSocketE2E, StatesArriveInRevisionOrderWithTheirOwnRevisionsState) {
  ServerFixture server;
  RestSession s;
  ASSERT_NO_FATAL_FAILURE(createRestSession(server.port(), &s, 12));
  constexpr int kClients = 6, kEditsPerClient = 30, kRestEdits = 20;
  std::vector<std::unique_ptr<SessionWs>> clients;
  for (int k = 0; k < kClients; ++k) {
    clients.push_back(std::make_unique<SessionWs>(30'000ms));
    ASSERT_FALSE(clients.back()->connect(server.port(), s.id));
    ASSERT_TRUE(clients.back()->readOp("hello"));
  }
  // Everybody edits at once: each WebSocket client fires its drags without waiting, a REST client
  // PATCHes meanwhile.
  std::vector<std::thread> editors;
  for (int k = 0; k < kClients; ++k)
    editors.emplace_back([&, k] {
      for (int e = 0; e < kEditsPerClient; ++e)
        clients[k]->send({{"op", "move_constraint"}, {"sticker", "s1"}, {"constraint", s.constraints[(k + e) % 12]},
                          {"image", {100.0 + k, 50.0 + e}}, {"seq", e}});
    });
  editors.emplace_back([&] {
    for (int e = 0; e < kRestEdits; ++e)
      httpCall(server.port(), http::verb::patch, "/v1/sessions/" + s.id + "/stickers/s1/constraints/" + s.constraints[e % 12],
               json{{"image", {300.0, 20.0 + e}}}.dump());
  });
  for (std::thread& t : editors) t.join();
  const uint64_t last = s.revision + kClients * kEditsPerClient + kRestEdits;

  // The WebSocket edits were sent without waiting: every client has seen the last state only once
  // every edit is applied (and journaled, which precedes its broadcast).
  for (int k = 0; k < kClients; ++k)
    ASSERT_TRUE(clients[k]->readUntil([&](const SessionWs::Msg& m) {
      return !m.binary && m.j.value("op", "") == "state" && m.j["revision"] == last;
    }, 30'000ms)) << "client " << k << " never saw the state of revision " << last;
  // The state of every revision, from the journal (what a restart would replay).
  auto record = server.store().loadSession(s.id);
  ASSERT_TRUE(record) << record.status().toString();
  ASSERT_EQ(record->last_revision, last);
  std::vector<json> truth(last + 1);
  SessionState state;
  const MeshSize mesh{sceneData().scene.model.numVertices(), sceneData().scene.model.numFaces()};
  for (const JournalEntry& e : record->journal) {
    auto applied = applyEdit(state, json::parse(e.edit_json), mesh);
    ASSERT_TRUE(applied) << applied.status().toString();
    state = applied->state;
    truth[e.revision] = toJson(state);
  }

  for (int k = 0; k < kClients; ++k) {
    SessionWs& c = *clients[k];
    uint64_t previous = s.revision;
    int states = 0, acks = 0;
    for (const SessionWs::Msg& m : c.log) {
      if (m.binary || !m.j.is_object()) continue;
      if (m.j["op"] == "ack") ++acks;
      if (m.j["op"] != "state") continue;
      const uint64_t r = m.j["revision"];
      EXPECT_GT(r, previous) << "client " << k << ": state " << r << " after state " << previous;
      previous = r;
      ++states;
      ASSERT_LE(r, last);
      EXPECT_EQ(m.j["state"], truth[r]) << "client " << k << ": the state labelled revision " << r
                                        << " is not that revision's";
    }
    EXPECT_EQ(states, kClients * kEditsPerClient + kRestEdits) << "client " << k << " missed states";
    EXPECT_EQ(acks, kEditsPerClient);
  }
}

TEST(SessionSocketE2E, ClientsJoiningASessionBeingBuiltHoldNoWorker) {
  // Two workers, four clients joining a session whose setup takes seconds: other requests are still
  // answered meanwhile (the joins wait on the build's progress events, not on a worker).
  FixtureOptions fo;
  fo.max_body_bytes = 64u << 20;
  fo.server = [](ServerOptions& so) { so.worker_threads = 2; };
  ServerFixture server(fo);
  const TempDir dir("big");
  const Mesh big = makeUVSphere(1.0, 180, 360);  // ~130K faces: a setup of seconds
  ASSERT_TRUE(writeObj(big, (dir.path() / "big.obj").string()).isOk());
  HttpRes res = httpCall(server.port(), http::verb::post, "/v1/sessions?async=1&format=obj",
                         readFile(dir.path() / "big.obj"));
  ASSERT_EQ(res.result_int(), 202u) << describe(res);
  const std::string id = jsonBody(res)["id"];
  std::vector<std::unique_ptr<SessionWs>> joiners;
  for (int k = 0; k < 4; ++k) {
    joiners.push_back(std::make_unique<SessionWs>(60'000ms));
    ASSERT_FALSE(joiners.back()->connect(server.port(), id));
  }
  // Each joiner gets progress at once.
  for (auto& j : joiners) ASSERT_TRUE(j->readOp("progress", 10'000ms));
  const auto t0 = std::chrono::steady_clock::now();
  res = httpCall(server.port(), http::verb::get, "/readyz");
  EXPECT_EQ(res.result_int(), 200u);
  const auto answered = std::chrono::steady_clock::now() - t0;
  auto build = server.manager().buildStatus(id);
  ASSERT_TRUE(build);
  EXPECT_FALSE(build->done) << "the build ended before the check: the test proves nothing (make the mesh bigger)";
  std::printf("[ e2e ] /readyz answered in %.1f ms while 4 clients waited for the build (stage %s)\n",
              std::chrono::duration<double, std::milli>(answered).count(), build->stage.c_str());
  // And the joiners get their opening once it is ready: the last progress, then hello.
  for (auto& j : joiners) {
    const auto* hello = j->readOp("hello", 60'000ms);
    ASSERT_TRUE(hello) << j->last_error.message();
    int progress_after_hello = 0;
    bool seen_hello = false;
    for (const auto& m : j->log) {
      if (m.binary) continue;
      if (m.j.value("op", "") == "hello") seen_hello = true;
      if (seen_hello && m.j.value("op", "") == "progress") ++progress_after_hello;
    }
    EXPECT_EQ(progress_after_hello, 0);
  }
}

}  // namespace
}  // namespace flexi::server::e2e
