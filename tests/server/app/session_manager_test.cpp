// SessionManager limits and the OBJ download, without sockets (the Api router called directly).
#include "server/app/session_manager.h"

#include <gtest/gtest.h>
#include <sched.h>
#include <unistd.h>

#include <algorithm>

#include <condition_variable>
#include <future>
#include <filesystem>
#include <fstream>
#include <map>
#include <mutex>
#include <sstream>
#include <thread>

#include "core/image/image_io.h"
#include "core/io/mesh_reader.h"
#include "core/io/obj_writer.h"
#include "core/mesh/primitives.h"
#include "server/app/api.h"
#include "server/store/sqlite_store.h"
#include "tests/server/app/holding_store.h"
#include "tests/server/app/mesh_dir_fixture.h"
#include "tests/server/app/zip_test_util.h"

namespace flexi::server {
namespace {

struct Fixture : MeshDirFixture {
  Fixture() : MeshDirFixture("flexi_manager_") {}
};

ManagerOptions small() {
  ManagerOptions o;
  o.texturing.atlas_size = 256;
  o.texturing.renderer.kind = render::RendererKind::kCpu;
  return o;
}

// A SQLite store in the fixture's folder, behind a HoldingStore; null (and a failure) if it cannot open.
std::shared_ptr<test::HoldingStore> holdingStore(const Fixture& f) {
  auto sqlite = openSqliteStore((f.dir / "store").string());
  EXPECT_TRUE(sqlite.hasValue()) << sqlite.status().toString();
  return sqlite ? std::make_shared<test::HoldingStore>(std::move(sqlite).value()) : nullptr;
}

// Releases a HoldingStore when the test leaves, also when an assertion returns early.
struct ReleaseOnExit {
  test::HoldingStore& s;
  ~ReleaseOnExit() { s.release(); }
};

// An 8 x 8 grey photo stored as an image asset; its id.
std::string storePhoto(SessionManager& sessions) {
  Image8 photo;
  photo.width = photo.height = 8;
  photo.rgba.assign(8 * 8 * 4, 200);
  auto png = encodeImage(photo);
  EXPECT_TRUE(png.hasValue());
  if (!png) return {};
  auto stored = sessions.putImage(std::string_view(reinterpret_cast<const char*>(png->data()), png->size()), "p");
  EXPECT_TRUE(stored.hasValue());
  return stored ? stored->id : std::string();
}

TEST(SessionManager, TheSessionLimitRefusesCreationWith503) {
  Fixture f;
  auto store = openSqliteStore((f.dir / "store").string());
  ASSERT_TRUE(store.hasValue());
  ManagerOptions o = small();
  o.max_sessions = 1;
  SessionManager sessions(std::move(store).value(), o);
  ASSERT_TRUE(sessions.create(f.obj, "obj").hasValue());
  auto second = sessions.create(f.obj, "obj");
  ASSERT_FALSE(second.hasValue());
  EXPECT_EQ(second.status().code(), StatusCode::kResourceExhausted);
  EXPECT_NE(second.status().message().find("maximum of 1 sessions"), std::string::npos);
  Api api(sessions, {});
  Request req{http::verb::post, "/v1/sessions?format=obj", 11};
  req.body() = f.obj;
  auto res = std::get<Response>(api.handle(req));
  EXPECT_EQ(res.result_int(), 503u);
  EXPECT_EQ(res[http::field::retry_after], "3600");
  EXPECT_NE(res.body().find("maximum of 1 sessions"), std::string::npos) << res.body();
}

TEST(SessionManager, ObjDownloadIsAZipOfObjMtlAndPng) {
  Fixture f;
  auto store = openSqliteStore((f.dir / "store").string());
  ASSERT_TRUE(store.hasValue());
  SessionManager sessions(std::move(store).value(), small());
  auto s = sessions.create(f.obj, "obj");
  ASSERT_TRUE(s.hasValue()) << s.status().toString();
  Api api(sessions, {});
  Request req{http::verb::get, "/v1/sessions/" + (*s)->id() + "/model.zip", 11};
  auto res = std::get<Response>(api.handle(req));
  ASSERT_EQ(res.result_int(), 200u) << res.body();
  EXPECT_EQ(res[http::field::content_type], "application/zip");
  // Read back: exactly the three files, each whole (CRC-checked).
  const std::map<std::string, std::string> files = test::readZip(res.body());
  ASSERT_EQ(files.size(), 3u);
  ASSERT_TRUE(files.count("model.obj") && files.count("model.mtl") && files.count("model.png"));
  // The OBJ: the uploaded mesh's faces (the engine's own reader, and the f lines), with the
  // atlas UVs, using the material of model.mtl.
  const std::string& obj = files.at("model.obj");
  auto mesh = readMeshFromMemory(obj, "model.obj");
  ASSERT_TRUE(mesh.hasValue()) << mesh.status().toString();
  const Mesh uploaded = makeCylinder(1.0, 2.0, 16, 4, true);
  EXPECT_EQ(mesh->numFaces(), uploaded.numFaces());
  EXPECT_TRUE(mesh->hasUVs());
  size_t f_lines = 0;
  for (size_t at = 0; (at = obj.find("\nf ", at)) != std::string::npos; ++at) ++f_lines;
  EXPECT_EQ(f_lines, static_cast<size_t>(uploaded.numFaces()));
  EXPECT_NE(obj.find("mtllib model.mtl\n"), std::string::npos) << obj.substr(0, 300);
  // The MTL: its diffuse map is the PNG in the archive.
  EXPECT_NE(files.at("model.mtl").find("\nmap_Kd model.png\n"), std::string::npos) << files.at("model.mtl");
  // The PNG: the session's atlas, decoded.
  const std::string& png = files.at("model.png");
  auto atlas = readImageFromMemory(
      std::span<const uint8_t>(reinterpret_cast<const uint8_t*>(png.data()), png.size()), "model.png");
  ASSERT_TRUE(atlas.hasValue()) << atlas.status().toString();
  EXPECT_EQ(atlas->width, 256);
  EXPECT_EQ(atlas->height, 256);
}

std::string icosphereObj(const std::filesystem::path& dir) {
  // No UVs: the atlas is generated (segmentation, LSCM, packing), the longest part of the setup.
  EXPECT_TRUE(writeObj(makeIcosphere(1.0, 4), (dir / "ico.obj").string()).isOk());
  std::ifstream in(dir / "ico.obj", std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

TEST(SessionManager, AsynchronousCreateReportsProgressThenTheSessionWorks) {
  Fixture f;
  auto store = holdingStore(f);
  ASSERT_TRUE(store);
  SessionManager sessions(store, small());
  Api api(sessions, {});
  // The build is held where it stores the mesh (after the engine's setup), until released below.
  store->arm();
  ReleaseOnExit release{*store};
  Request post{http::verb::post, "/v1/sessions?async=1&format=obj", 11};
  post.body() = icosphereObj(f.dir);
  auto res = std::get<Response>(api.handle(post));
  ASSERT_EQ(res.result_int(), 202u) << res.body();
  const std::string id = nlohmann::json::parse(res.body())["id"];
  EXPECT_EQ(res[http::field::location], "/v1/sessions/" + id);
  std::vector<std::string> stages;
  double last = -1;
  auto poll = [&] {
    auto b = sessions.buildStatus(id);
    EXPECT_TRUE(b.has_value());
    if (!b) return SessionManager::BuildStatus{};
    EXPECT_GE(b->fraction, last);  // never goes back
    last = b->fraction;
    if (stages.empty() || stages.back() != b->stage) stages.push_back(b->stage);
    return *b;
  };
  // Progress while the setup runs, up to the hold.
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(30);
  while (!store->waitHeld(std::chrono::seconds(0))) {
    ASSERT_FALSE(poll().done) << "the build ended without storing its mesh";
    ASSERT_LT(std::chrono::steady_clock::now(), deadline) << "the build never reached the store";
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  // Held, so still building: GET answers 202 with the progress, every other route 409.
  const SessionManager::BuildStatus held = poll();
  EXPECT_FALSE(held.done);
  EXPECT_EQ(held.stage, "painter");
  EXPECT_DOUBLE_EQ(held.fraction, 1.0);
  Request get{http::verb::get, "/v1/sessions/" + id, 11};
  auto g = std::get<Response>(api.handle(get));
  ASSERT_EQ(g.result_int(), 202u) << g.body();
  const nlohmann::json building = nlohmann::json::parse(g.body());
  EXPECT_EQ(building["status"], "building");
  EXPECT_EQ(building["stage"], "painter");
  EXPECT_EQ(building["fraction"], 1.0);
  for (const std::string route : {"/atlas", "/model.glb", "/mapping?sticker=s1"}) {
    Request other{http::verb::get, "/v1/sessions/" + id + route, 11};
    EXPECT_EQ(std::get<Response>(api.handle(other)).result_int(), 409u) << route;
  }
  Request edit{http::verb::post, "/v1/sessions/" + id + "/edits", 11};
  edit.body() = R"({"op": "add_sticker", "image": "x"})";
  EXPECT_EQ(std::get<Response>(api.handle(edit)).result_int(), 409u);
  // Released: the build ends, and the session works.
  store->release();
  while (!poll().done) {
    ASSERT_LT(std::chrono::steady_clock::now(), deadline) << "the build never ended";
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  EXPECT_TRUE(sessions.buildStatus(id)->error.isOk()) << sessions.buildStatus(id)->error.toString();
  EXPECT_EQ(stages.back(), "ready");
  EXPECT_DOUBLE_EQ(last, 1.0);
  std::string seen;
  for (const auto& st : stages) seen += st + " ";
  std::printf("build stages seen: %s\n", seen.c_str());
  EXPECT_GE(stages.size(), 2u) << seen;  // at least painter (held) and ready; earlier ones as polled
  auto done = std::get<Response>(api.handle(get));
  ASSERT_EQ(done.result_int(), 200u) << done.body();
  EXPECT_TRUE(nlohmann::json::parse(done.body())["atlas"]["generated"].get<bool>());
}

TEST(SessionManager, AFailedAsynchronousBuildIsReportedAsAProblem) {
  Fixture f;
  auto store = openSqliteStore((f.dir / "store").string());
  ASSERT_TRUE(store.hasValue());
  ManagerOptions o = small();
  o.texturing.atlas_size = 100;  // below the smallest atlas: the setup fails after the 202
  SessionManager sessions(std::move(store).value(), o);
  Api api(sessions, {});
  auto id = sessions.createAsync(f.obj, "obj");
  ASSERT_TRUE(id.hasValue()) << id.status().toString();
  ASSERT_TRUE([&] {
    for (int k = 0; k < 10000; ++k) {
      if (sessions.buildStatus(*id)->done) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
    return false;
  }());
  EXPECT_FALSE(sessions.buildStatus(*id)->error.isOk());
  Request get{http::verb::get, "/v1/sessions/" + *id, 11};
  auto res = std::get<Response>(api.handle(get));
  EXPECT_EQ(res.result_int(), 422u) << res.body();
  EXPECT_NE(res.body().find("building the session failed"), std::string::npos) << res.body();
  // A mesh that does not parse is refused at once, not after a 202.
  EXPECT_FALSE(sessions.createAsync("not a mesh", "obj").hasValue());
}

// An edit's "request" id makes a resend harmless: the first answer comes back, nothing is applied
// again (no second sticker, no second constraint, no second undo), and the ids are remembered
// from the journal after a restart.
// A malformed edit is decoded and refused where it arrives, before the session is locked: while
// another edit holds the session (its journal append is held in the store), a malformed one is
// answered at once, with the same 422 problem over REST, and nothing reaches the store.
TEST(SessionManager, AMalformedEditIsRefusedWithoutWaitingForTheSession) {
  Fixture f;
  auto store = holdingStore(f);
  ASSERT_TRUE(store);
  SessionManager sessions(store, small());
  Api api(sessions, {});
  auto session = sessions.create(f.obj, "obj");
  ASSERT_TRUE(session.hasValue()) << session.status().toString();
  std::shared_ptr<LiveSession> s = *session;
  const std::string image = storePhoto(sessions);
  ASSERT_FALSE(image.empty());

  store->armAppends();
  ReleaseOnExit release{*store};
  auto held = std::async(std::launch::async, [&] {
    return s->edit(nlohmann::json{{"op", "add_sticker"}, {"image", image}});
  });
  ASSERT_TRUE(store->waitHeld(std::chrono::seconds(30))) << "the edit never reached the journal";
  auto malformed = std::async(std::launch::async, [&] {
    return s->edit(nlohmann::json{{"op", "add_sticker"}, {"image", image}, {"opacity", 1}});
  });
  ASSERT_EQ(malformed.wait_for(std::chrono::seconds(10)), std::future_status::ready)
      << "a malformed edit waited for the session";
  auto refused = malformed.get();
  ASSERT_FALSE(refused.hasValue());
  EXPECT_EQ(refused.status().message(), "unknown field \"opacity\" for op \"add_sticker\"");
  Request post{http::verb::post, "/v1/sessions/" + s->id() + "/edits", 11};
  post.body() = R"({"op": "move_sticker", "sticker": "s1", "index": 1.5})";
  auto rest = std::async(std::launch::async, [&] { return std::get<Response>(api.handle(post)); });
  ASSERT_EQ(rest.wait_for(std::chrono::seconds(10)), std::future_status::ready)
      << "a malformed REST edit waited for the session";
  const Response problem = rest.get();
  EXPECT_EQ(problem.result_int(), 422u) << problem.body();
  EXPECT_NE(problem.body().find("index: expected an integer"), std::string::npos) << problem.body();

  store->release();
  auto accepted = held.get();
  ASSERT_TRUE(accepted.hasValue()) << accepted.status().toString();
  EXPECT_EQ(accepted->revision, 1u);
  EXPECT_EQ(s->revision(), 1u);
  auto record = store->loadSession(s->id());
  ASSERT_TRUE(record.hasValue());
  EXPECT_EQ(record->journal.size(), 1u);  // only the accepted edit
}

TEST(SessionManager, ARepeatedRequestIdIsAnsweredOnceAndRememberedAfterARestart) {
  Fixture f;
  std::string id, image;
  using nlohmann::json;
  {
    auto store = openSqliteStore((f.dir / "store").string());
    ASSERT_TRUE(store.hasValue());
    SessionManager sessions(std::move(store).value(), small());
    auto session = sessions.create(f.obj, "obj");
    ASSERT_TRUE(session.hasValue()) << session.status().toString();
    LiveSession& s = **session;
    id = s.id();
    image = storePhoto(sessions);
    ASSERT_FALSE(image.empty());
    const json add_sticker = {{"op", "add_sticker"}, {"image", image}, {"request", "page1.1"}};
    auto a = s.edit(add_sticker);
    ASSERT_TRUE(a.hasValue()) << a.status().toString();
    EXPECT_EQ(a->revision, 1u);
    EXPECT_EQ(a->created, "s1");
    EXPECT_FALSE(a->repeated);
    auto again = s.edit(add_sticker);
    ASSERT_TRUE(again.hasValue());
    EXPECT_TRUE(again->repeated);
    EXPECT_EQ(again->revision, 1u);
    EXPECT_EQ(again->created, "s1");
    EXPECT_EQ(s.revision(), 1u);
    EXPECT_EQ(s.state().stickers.size(), 1u);
    const json add_constraint = {{"op", "add_constraint"},
                                 {"sticker", "s1"},
                                 {"mesh", {{"vertex", 3}}},
                                 {"image", {2, 3}},
                                 {"request", "page1.2"}};
    ASSERT_EQ(s.edit(add_constraint)->created, "c2");
    EXPECT_TRUE(s.edit(add_constraint)->repeated);
    EXPECT_EQ(s.state().stickers[0].constraints.size(), 1u);
    const json undo = {{"op", "undo"}, {"request", "page1.3"}};
    ASSERT_EQ(s.edit(undo)->revision, 3u);
    EXPECT_TRUE(s.edit(undo)->repeated);  // not a second undo: the sticker stays
    EXPECT_EQ(s.revision(), 3u);
    EXPECT_EQ(s.state().stickers.size(), 1u);
    EXPECT_TRUE(s.state().stickers[0].constraints.empty());
    // Bad ids are refused, with nothing applied.
    for (const json& bad : {json(""), json(7), json(std::string(65, 'r'))}) {
      auto r = s.edit({{"op", "redo"}, {"request", bad}});
      ASSERT_FALSE(r.hasValue()) << bad.dump();
      EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument);
      EXPECT_EQ(r.status().message(), "request: a request id is 1 to 64 bytes");
    }
    EXPECT_EQ(s.revision(), 3u);
  }
  // After a restart: the journal replays, and the ids in it are remembered.
  auto store = openSqliteStore((f.dir / "store").string());
  ASSERT_TRUE(store.hasValue());
  SessionManager sessions(std::move(store).value(), small());
  auto session = sessions.get(id);
  ASSERT_TRUE(session.hasValue()) << session.status().toString();
  LiveSession& s = **session;
  EXPECT_EQ(s.revision(), 3u);
  auto resent = s.edit({{"op", "add_constraint"},
                        {"sticker", "s1"},
                        {"mesh", {{"vertex", 3}}},
                        {"image", {2, 3}},
                        {"request", "page1.2"}});
  ASSERT_TRUE(resent.hasValue());
  EXPECT_TRUE(resent->repeated);
  EXPECT_EQ(resent->revision, 2u);
  EXPECT_EQ(resent->created, "c2");
  EXPECT_TRUE(s.edit({{"op", "undo"}, {"request", "page1.3"}})->repeated);
  EXPECT_EQ(s.revision(), 3u);
  auto fresh = s.edit({{"op", "redo"}, {"request", "page2.1"}});
  ASSERT_TRUE(fresh.hasValue()) << fresh.status().toString();
  EXPECT_EQ(fresh->revision, 4u);
  EXPECT_EQ(s.state().stickers[0].constraints.size(), 1u);
}

// ---- render scheduling ------------------------------------------------------------------------

// Records, in order, which session each paint belongs to, and can hold a render thread inside
// the first paint of one session until the test lets it go: the CPU renderer behind the sessions'
// test seam (TexturingOptions::make_renderer), each session's named by creation order ("A", "B").
// A paint holds only the session's engine lock, so the session takes edits meanwhile.
struct PaintLog {
  std::mutex mu;
  std::condition_variable cv;
  std::vector<std::string> paints;  // session names, in the order their paints began
  int created = 0;
  std::string hold;  // the session whose first paint waits for `released`
  bool holding = false, released = false;
  size_t count(const std::string& name) {
    return static_cast<size_t>(std::count(paints.begin(), paints.end(), name));
  }
};

class LoggingRenderer final : public render::Renderer {
 public:
  LoggingRenderer(std::unique_ptr<render::Renderer> inner, std::shared_ptr<PaintLog> log, std::string name)
      : inner_(std::move(inner)), log_(std::move(log)), name_(std::move(name)) {}
  std::string name() const override { return inner_->name(); }
  Status buildDBuffers(std::span<const render::Layer> layers) override { return inner_->buildDBuffers(layers); }
  Expected<std::vector<uint8_t>> visible(int layer, std::span<const float> image_xy,
                                         std::span<const float> depth) override {
    return inner_->visible(layer, image_xy, depth);
  }
  Expected<render::PaintResult> paint(const render::AtlasTarget& target,
                                      std::span<const render::Layer> layers) override {
    {
      std::unique_lock<std::mutex> lock(log_->mu);
      log_->paints.push_back(name_);
      log_->cv.notify_all();
      if (name_ == log_->hold && !log_->holding) {
        log_->holding = true;
        log_->cv.wait(lock, [&] { return log_->released; });
      }
    }
    return inner_->paint(target, layers);
  }

 private:
  std::unique_ptr<render::Renderer> inner_;
  std::shared_ptr<PaintLog> log_;
  std::string name_;
};

ManagerOptions logged(const std::shared_ptr<PaintLog>& log, int render_threads) {
  ManagerOptions o = small();
  o.render_threads = render_threads;
  // Full frames only (these tests' edits are not drags): no preview painter, whose one warm-up
  // paint after a session's first full frame (TexturingEngine::prepareDrags) would be logged too.
  o.texturing.preview_half = false;
  o.texturing.make_renderer = [log](const render::RendererOptions& ro) -> Expected<std::unique_ptr<render::Renderer>> {
    FLEXI_ASSIGN_OR_RETURN(std::unique_ptr<render::Renderer> cpu, render::createRenderer(ro));
    std::string name;
    {
      std::lock_guard<std::mutex> lock(log->mu);
      name = std::string(1, static_cast<char>('A' + log->created++));
    }
    return std::unique_ptr<render::Renderer>(new LoggingRenderer(std::move(cpu), log, name));
  };
  return o;
}

std::string storeTinyPhoto(SessionManager& sessions) {
  Image8 photo;
  photo.width = photo.height = 8;
  photo.rgba.assign(8 * 8 * 4, 200);
  auto png = encodeImage(photo);
  EXPECT_TRUE(png.hasValue());
  auto stored = sessions.putImage(std::string_view(reinterpret_cast<const char*>(png->data()), png->size()), "p");
  EXPECT_TRUE(stored.hasValue());
  return stored->id;
}

// One render thread; session A is edited again and again while it is being painted, B once,
// after all of A's edits. B's frame must come before A's second one: a session edited during its
// own paint waits behind every session that became dirty meanwhile. (Before, the render queue was
// first come first served by the time a session was queued, so A, queued again by its first edit
// during the paint, went first and a session editing continuously took every other frame.)
TEST(SessionManager, ABusySessionDoesNotStarveAnotherOnOneRenderThread) {
  Fixture f;
  auto store = openSqliteStore((f.dir / "store").string());
  ASSERT_TRUE(store.hasValue());
  auto shared = std::make_shared<PaintLog>();
  PaintLog& log = *shared;
  log.hold = "A";
  SessionManager sessions(std::move(store).value(), logged(shared, 1));
  auto a = sessions.create(f.obj, "obj");
  auto b = sessions.create(f.obj, "obj");
  ASSERT_TRUE(a.hasValue() && b.hasValue());
  const std::string image = storeTinyPhoto(sessions);
  (*a)->subscribe({});  // frames are painted for subscribers only
  (*b)->subscribe({});
  using nlohmann::json;
  ASSERT_TRUE((*a)->edit({{"op", "add_sticker"}, {"image", image}}).hasValue());
  {
    std::unique_lock<std::mutex> lock(log.mu);
    log.cv.wait(lock, [&] { return log.holding; });  // A's first paint holds the render thread
  }
  for (int k = 0; k < 5; ++k)
    ASSERT_TRUE((*a)
                    ->edit({{"op", "add_constraint"}, {"sticker", "s1"}, {"mesh", {{"vertex", k}}}, {"image", {1, 2}}})
                    .hasValue());
  ASSERT_TRUE((*b)->edit({{"op", "add_sticker"}, {"image", image}}).hasValue());
  {
    std::unique_lock<std::mutex> lock(log.mu);
    log.released = true;
    log.cv.notify_all();
    log.cv.wait(lock, [&] { return log.count("A") >= 2 && log.count("B") >= 1; });
    ASSERT_GE(log.paints.size(), 3u);
    EXPECT_EQ(log.paints[0], "A");
    EXPECT_EQ(log.paints[1], "B") << "A was painted twice before B was painted once";
    EXPECT_EQ(log.paints[2], "A");
  }
}

// Two render threads; while one is held inside A's frame, A is edited again, then B. The other
// thread must paint B: a session being painted is never taken by a second thread (which would
// only wait for the first one, leaving B without a painter).
TEST(SessionManager, ASessionBeingPaintedDoesNotTakeASecondRenderThread) {
  Fixture f;
  auto store = openSqliteStore((f.dir / "store").string());
  ASSERT_TRUE(store.hasValue());
  auto shared = std::make_shared<PaintLog>();
  PaintLog& log = *shared;
  log.hold = "A";
  SessionManager sessions(std::move(store).value(), logged(shared, 2));
  auto a = sessions.create(f.obj, "obj");
  auto b = sessions.create(f.obj, "obj");
  ASSERT_TRUE(a.hasValue() && b.hasValue());
  const std::string image = storeTinyPhoto(sessions);
  (*a)->subscribe({});
  (*b)->subscribe({});
  using nlohmann::json;
  ASSERT_TRUE((*a)->edit({{"op", "add_sticker"}, {"image", image}}).hasValue());
  {
    std::unique_lock<std::mutex> lock(log.mu);
    log.cv.wait(lock, [&] { return log.holding; });
  }
  ASSERT_TRUE(
      (*a)->edit({{"op", "add_constraint"}, {"sticker", "s1"}, {"mesh", {{"vertex", 0}}}, {"image", {1, 2}}}).hasValue());
  ASSERT_TRUE((*b)->edit({{"op", "add_sticker"}, {"image", image}}).hasValue());
  std::unique_lock<std::mutex> lock(log.mu);
  // A liveness bound, not a speed check: B's paint needs nothing but the free render thread;
  // without it, it would never begin while A's is held.
  const bool b_painted = log.cv.wait_for(lock, std::chrono::seconds(60), [&] { return log.count("B") >= 1; });
  EXPECT_TRUE(b_painted) << "B was not painted while A's paint held the other render thread";
  EXPECT_EQ(log.count("A"), 1u);  // A's second paint waits for its first
  log.released = true;
  log.cv.notify_all();
  log.cv.wait(lock, [&] { return log.count("A") >= 2; });  // and then comes
}

TEST(SessionManager, RenderThreadsDefaultToTheMachine) {
  Fixture f;
  auto store = openSqliteStore((f.dir / "store").string());
  ASSERT_TRUE(store.hasValue());
  ManagerOptions o = small();
  EXPECT_EQ(o.render_threads, 0);  // the default: sized by the manager
  SessionManager sessions(std::move(store).value(), o);
  EXPECT_EQ(sessions.options().render_threads, defaultRenderThreads());
  EXPECT_GE(defaultRenderThreads(), 1);
  cpu_set_t set;
  CPU_ZERO(&set);
  ASSERT_EQ(::sched_getaffinity(0, sizeof(set), &set), 0);
  EXPECT_LE(defaultRenderThreads(), CPU_COUNT(&set));  // never more than this process may use
}

}  // namespace
}  // namespace flexi::server
