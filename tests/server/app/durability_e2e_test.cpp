// The real `flexistickers serve` process (FLEXI_CLI_PATH) on 127.0.0.1: every acknowledged edit
// survives kill -9 (the restarted server on the same data directory shows the session at the last
// acknowledged revision with every edit in it), and SIGTERM stops it gracefully (WebSockets closed
// 1001, exit status 0) within seconds.
#include <gtest/gtest.h>

#include "tests/server/app/e2e_test_util.h"

namespace flexi::server::e2e {
namespace {

struct Serve {
  std::unique_ptr<ChildProcess> process;
  std::uint16_t port = 0;
  std::string demo;  // the demo session's id
};

void startServe(const std::filesystem::path& data, Serve* out, const std::vector<std::string>& extra = {}) {
  std::vector<std::string> argv{FLEXI_CLI_PATH, "serve",    "--host", "127.0.0.1",     "--port",         "0",
                                "--data",        data.string(), "--renderer", "cpu", "--atlas-size", "256",
                                "--workers",     "2",       "--render-threads", "1"};
  argv.insert(argv.end(), extra.begin(), extra.end());
  out->process = std::make_unique<ChildProcess>(argv);
  const auto serving = out->process->waitForLine("serving on http://127.0.0.1:", 15s);
  ASSERT_TRUE(serving) << "no \"serving on\" line; stderr:\n" << out->process->stderrText();
  out->port = static_cast<std::uint16_t>(std::atoi(serving->c_str()));
  ASSERT_GT(out->port, 0) << *serving;
  const auto demo = out->process->waitForLine("?session=", 5s);
  ASSERT_TRUE(demo && demo->size() >= 32) << "no demo session line; stderr:\n" << out->process->stderrText();
  out->demo = demo->substr(0, 32);
}

json* findConstraint(json& state, const std::string& id) {
  for (json& c : state["stickers"][0]["constraints"])
    if (c["id"] == id) return &c;
  return nullptr;
}

double seconds(std::chrono::steady_clock::time_point since) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - since).count();
}

TEST(DurabilityE2E, AcknowledgedEditsSurviveKill9) {
  const TempDir dir("durability");
  const std::filesystem::path data = dir.path() / "data";
  auto t0 = std::chrono::steady_clock::now();
  Serve first;
  ASSERT_NO_FATAL_FAILURE(startServe(data, &first));
  std::printf("[ e2e ] serve started with a new demo session in %.2f s\n", seconds(t0));
  const std::uint16_t port = first.port;
  const std::string base = "/v1/sessions/" + first.demo;
  HttpRes res = httpCall(port, http::verb::get, base);
  ASSERT_EQ(res.result_int(), 200u) << describe(res);
  json session = jsonBody(res);
  uint64_t revision = session["revision"];
  const json& constraints = session["state"]["stickers"][0]["constraints"];
  ASSERT_GE(constraints.size(), 6u) << session.dump();
  const std::string original_name = session["state"]["stickers"][0]["name"];
  std::vector<std::string> ids;
  for (const json& c : constraints) ids.push_back(c["id"]);

  // Each edit must be acknowledged with the next revision.
  auto edit = [&](http::verb verb, const std::string& target, const json& body, unsigned status) -> json {
    const HttpRes r = httpCall(port, verb, base + target, body.is_null() ? "" : body.dump());
    EXPECT_EQ(r.result_int(), status) << target << ": " << describe(r);
    const json ack = jsonBody(r);
    EXPECT_EQ(ack.value("revision", uint64_t{0}), revision + 1) << target << ": " << r.body();
    revision = ack.value("revision", revision);
    return ack;
  };
  const auto c_at = [&](size_t k) { return "/stickers/s1/constraints/" + ids[k]; };
  edit(http::verb::patch, c_at(0), {{"image", {111.5, 222.25}}}, 200);
  edit(http::verb::patch, c_at(1), {{"mesh", {{"vertex", 100}}}}, 200);
  const json added =
      edit(http::verb::post, "/stickers/s1/constraints", {{"mesh", {{"vertex", 500}}}, {"image", {600.0, 400.0}}}, 201);
  const std::string added_id = added.value("created", "");
  EXPECT_FALSE(added_id.empty());
  edit(http::verb::delete_, c_at(2), nullptr, 200);
  edit(http::verb::patch, "/stickers/s1", {{"name", "renamed before the crash"}}, 200);
  edit(http::verb::post, "/undo", nullptr, 200);  // the name comes back
  edit(http::verb::post, "/edits",
       {{"op", "move_constraint"}, {"sticker", "s1"}, {"constraint", ids[3]}, {"image", {333.0, 444.0}}}, 200);
  for (int k = 1; k <= 10; ++k)  // a drag
    edit(http::verb::patch, c_at(4), {{"image", {500.0 + k, 300.0 - k}}}, 200);
  ASSERT_FALSE(::testing::Test::HasFailure());
  res = httpCall(port, http::verb::get, base);
  json expected = jsonBody(res)["state"];
  ASSERT_EQ(jsonBody(res)["revision"], revision);
  // The last edit, and kill -9 the moment it is acknowledged.
  edit(http::verb::patch, c_at(5), {{"image", {777.0, 88.0}}}, 200);
  first.process->kill(SIGKILL);
  const auto status = first.process->waitExit(5000ms);
  ASSERT_TRUE(status) << "the server did not die from SIGKILL";
  EXPECT_TRUE(WIFSIGNALED(*status) && WTERMSIG(*status) == SIGKILL);
  const uint64_t acknowledged = revision;
  (*findConstraint(expected, ids[5]))["image"] = {777.0, 88.0};

  t0 = std::chrono::steady_clock::now();
  Serve second;
  ASSERT_NO_FATAL_FAILURE(startServe(data, &second));
  EXPECT_EQ(second.demo, first.demo) << "the restarted server made a new demo session";
  res = httpCall(second.port, http::verb::get, base);
  ASSERT_EQ(res.result_int(), 200u) << describe(res);
  std::printf("[ e2e ] restarted after kill -9 and replayed %llu revisions in %.2f s\n",
              static_cast<unsigned long long>(acknowledged), seconds(t0));
  session = jsonBody(res);
  EXPECT_EQ(session["revision"], acknowledged);
  json state = session["state"];
  EXPECT_EQ(state, expected);
  // Edit by edit.
  const json* c = findConstraint(state, ids[0]);
  ASSERT_NE(c, nullptr);
  EXPECT_EQ((*c)["image"], json({111.5, 222.25}));
  ASSERT_NE(c = findConstraint(state, ids[1]), nullptr);
  EXPECT_EQ((*c)["mesh"]["vertex"], 100);
  ASSERT_NE(c = findConstraint(state, added_id), nullptr);
  EXPECT_EQ((*c)["mesh"]["vertex"], 500);
  EXPECT_EQ(findConstraint(state, ids[2]), nullptr) << "the deleted constraint is back";
  EXPECT_EQ(state["stickers"][0]["name"], original_name) << "the undo was lost";
  EXPECT_EQ(session["can_undo"], true);
  ASSERT_NE(c = findConstraint(state, ids[3]), nullptr);
  EXPECT_EQ((*c)["image"], json({333.0, 444.0}));
  ASSERT_NE(c = findConstraint(state, ids[4]), nullptr);
  EXPECT_EQ((*c)["image"], json({510.0, 290.0}));
  ASSERT_NE(c = findConstraint(state, ids[5]), nullptr);
  EXPECT_EQ((*c)["image"], json({777.0, 88.0})) << "the last acknowledged edit was lost";
  // The recovered session works: it paints, and takes the next edit as the next revision.
  res = httpCall(second.port, http::verb::get, base + "/atlas");
  EXPECT_EQ(res.result_int(), 200u) << describe(res);
  EXPECT_EQ(res["X-Revision"], std::to_string(acknowledged));
  res = httpCall(second.port, http::verb::patch, base + c_at(0), json{{"image", {1.0, 2.0}}}.dump());
  ASSERT_EQ(res.result_int(), 200u) << describe(res);
  EXPECT_EQ(jsonBody(res)["revision"], acknowledged + 1);
  second.process->kill(SIGTERM);
  EXPECT_TRUE(second.process->waitExit(5000ms));
}

// kill -9 in the middle of a burst of WebSocket edits: every acknowledged one is back, and the
// state is exactly that of the revision the server came back at (no half-applied edit).
TEST(DurabilityE2E, WebSocketEditsInFlightAtKill9) {
  const TempDir dir("durability_ws");
  const std::filesystem::path data = dir.path() / "data";
  Serve first;
  ASSERT_NO_FATAL_FAILURE(startServe(data, &first));
  SessionWs ws;
  ASSERT_FALSE(ws.connect(first.port, first.demo));
  const SessionWs::Msg* hello = ws.readOp("hello");
  ASSERT_NE(hello, nullptr) << ws.last_error.message();
  const uint64_t base = hello->j["revision"];
  const std::string cid = hello->j["state"]["stickers"][0]["constraints"][0]["id"];
  const int burst = 40, kill_after = 12;
  auto imageOf = [](int k) { return json::array({100.0 + k, 50.0 + 0.5 * k}); };
  for (int k = 1; k <= burst; ++k)
    ASSERT_FALSE(ws.send(
        {{"op", "move_constraint"}, {"sticker", "s1"}, {"constraint", cid}, {"image", imageOf(k)}, {"seq", k}}));
  uint64_t acknowledged = base;
  int acks = 0;
  ASSERT_NE(ws.readUntil([&](const SessionWs::Msg& m) {
    if (m.binary || m.j.value("op", "") != "ack") return false;
    acknowledged = m.j["revision"];
    return ++acks == kill_after;
  }),
            nullptr)
      << ws.last_error.message();
  first.process->kill(SIGKILL);
  ASSERT_TRUE(first.process->waitExit(5000ms));
  EXPECT_EQ(acknowledged, base + kill_after);

  Serve second;
  ASSERT_NO_FATAL_FAILURE(startServe(data, &second));
  const HttpRes res = httpCall(second.port, http::verb::get, "/v1/sessions/" + first.demo);
  ASSERT_EQ(res.result_int(), 200u) << describe(res);
  const json session = jsonBody(res);
  const uint64_t revision = session["revision"];
  std::printf("[ e2e ] kill -9 after %d of %d edits acknowledged: back at revision %llu (acknowledged %llu)\n",
              kill_after, burst, static_cast<unsigned long long>(revision),
              static_cast<unsigned long long>(acknowledged));
  EXPECT_GE(revision, acknowledged) << "an acknowledged edit was lost";
  EXPECT_LE(revision, base + burst);
  // The state is the one of that revision: edit k moved the constraint to imageOf(k).
  const json& c = session["state"]["stickers"][0]["constraints"][0];
  EXPECT_EQ(c["id"], cid);
  EXPECT_EQ(c["image"], imageOf(static_cast<int>(revision - base)));
  second.process->kill(SIGTERM);
  EXPECT_TRUE(second.process->waitExit(5000ms));
}

// --snapshot-every bounds what a restart replays: with a snapshot every 5 edits, 12 edits and a
// kill -9 (no snapshot at a clean stop) leave a snapshot within 4 revisions of the last and only
// the journal after it; with the default (1000) the same run leaves no snapshot at all.
TEST(DurabilityE2E, SnapshotEveryBoundsTheJournalARestartReplays) {
  for (const bool every5 : {true, false}) {
    SCOPED_TRACE(every5 ? "--snapshot-every 5" : "the default");
    const TempDir dir("snapshot_every");
    const std::filesystem::path data = dir.path() / "data";
    Serve serve;
    ASSERT_NO_FATAL_FAILURE(startServe(data, &serve, every5 ? std::vector<std::string>{"--snapshot-every", "5"}
                                                           : std::vector<std::string>{}));
    const std::string base = "/v1/sessions/" + serve.demo;
    const json session = jsonBody(httpCall(serve.port, http::verb::get, base));
    const uint64_t start = session["revision"];
    const std::string c = session["state"]["stickers"][0]["constraints"][0]["id"];
    for (int k = 0; k < 12; ++k) {
      const HttpRes r = httpCall(serve.port, http::verb::patch, base + "/stickers/s1/constraints/" + c,
                                 json{{"image", {100.0 + k, 200.0}}}.dump());
      ASSERT_EQ(r.result_int(), 200u) << describe(r);
    }
    // The snapshot thread writes after the acks: wait until the store shows it (bounded), then crash.
    const uint64_t last = start + 12;
    const auto deadline = std::chrono::steady_clock::now() + 10s;
    // Snapshots are written after the acks, on the manager's snapshot thread (coalescing what is
    // pending): wait until the compacted journal reaches within 4 of the last revision.
    auto snapshotted = [&] {
      const std::string body = httpCall(serve.port, http::verb::get, "/metrics").body();
      const std::string key = "\nflexi_journal_entries_compacted_total ";
      const size_t at = body.find(key);
      return at != std::string::npos && std::strtoull(body.c_str() + at + key.size(), nullptr, 10) + 4 >= last;
    };
    if (every5)
      while (!snapshotted() && std::chrono::steady_clock::now() < deadline) std::this_thread::sleep_for(20ms);
    serve.process->kill(SIGKILL);
    ASSERT_TRUE(serve.process->waitExit(5000ms));
    auto store = openSqliteStore(data.string());
    ASSERT_TRUE(store) << store.status().toString();
    auto record = (*store)->loadSession(serve.demo);
    ASSERT_TRUE(record) << record.status().toString();
    EXPECT_EQ(record->last_revision, last);
    if (every5) {
      ASSERT_TRUE(record->snapshot) << "no snapshot after 12 edits with --snapshot-every 5";
      EXPECT_GE(record->snapshot->revision + 4, last) << "the last snapshot is more than 4 edits old";
      ASSERT_FALSE(record->journal.empty());
      EXPECT_EQ(record->journal.front().revision, record->snapshot->revision + 1) << "not compacted";
    } else {
      EXPECT_FALSE(record->snapshot) << "a snapshot at the default of 1000 after 12 edits";
      EXPECT_EQ(record->journal.size(), last);
    }
  }
}

TEST(DurabilityE2E, SigtermStopsGracefully) {
  const TempDir dir("sigterm");
  Serve serve;
  ASSERT_NO_FATAL_FAILURE(startServe(dir.path() / "data", &serve));
  SessionWs ws;
  ASSERT_FALSE(ws.connect(serve.port, serve.demo));
  ASSERT_NE(ws.readOp("hello"), nullptr) << ws.last_error.message();
  const auto t0 = std::chrono::steady_clock::now();
  serve.process->kill(SIGTERM);
  // The client is told the server is going away.
  EXPECT_EQ(ws.ws.readUntilClosed(), 1001) << ws.ws.last_error.message();
  const auto status = serve.process->waitExit(5000ms);
  ASSERT_TRUE(status) << "still running 5 s after SIGTERM; stderr:\n" << serve.process->stderrText();
  std::printf("[ e2e ] SIGTERM -> exit in %.3f s\n", seconds(t0));
  EXPECT_TRUE(WIFEXITED(*status)) << "killed by signal " << (WIFSIGNALED(*status) ? WTERMSIG(*status) : 0);
  EXPECT_EQ(WIFEXITED(*status) ? WEXITSTATUS(*status) : -1, 0) << serve.process->stderrText();
  EXPECT_NE(serve.process->stderrText().find("stopping"), std::string::npos);
  // Nothing listens any more.
  std::string error;
  EXPECT_EQ(httpCall(serve.port, http::verb::get, "/healthz", {}, {}, &error).result_int(), 0u);
}

TEST(DurabilityE2E, SigtermWithAShutdownDelayTurnsUnreadyBeforeItStopsAccepting) {
  // --shutdown-delay: after SIGTERM the server keeps serving but /readyz answers 503, so that a
  // balancer (Kubernetes endpoints, HAProxy's health check) takes it out before it closes.
  const TempDir dir("drain");
  Serve serve;
  ASSERT_NO_FATAL_FAILURE(startServe(dir.path() / "data", &serve, {"--shutdown-delay", "2"}));
  EXPECT_EQ(httpCall(serve.port, http::verb::get, "/readyz").result_int(), 200u);
  serve.process->kill(SIGTERM);
  ASSERT_TRUE(serve.process->waitForLine("draining", 5s)) << serve.process->stderrText();
  EXPECT_TRUE(isProblem(httpCall(serve.port, http::verb::get, "/readyz"), 503, "draining"));
  EXPECT_EQ(httpCall(serve.port, http::verb::get, "/healthz").result_int(), 200u);  // alive, still serving
  EXPECT_EQ(httpCall(serve.port, http::verb::get, "/v1/sessions/" + serve.demo).result_int(), 200u);
  const auto status = serve.process->waitExit(10'000ms);
  ASSERT_TRUE(status) << "still running 10 s after SIGTERM";
  EXPECT_EQ(WIFEXITED(*status) ? WEXITSTATUS(*status) : -1, 0) << serve.process->stderrText();
}

}  // namespace
}  // namespace flexi::server::e2e
