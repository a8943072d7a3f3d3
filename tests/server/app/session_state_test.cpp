// Session state and edits (server/app/session_state.h): pure, replayable, with exact errors; bad
// edits also through a live session (LiveSession::edit), which they must leave as it was.
#include "server/app/session_state.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <memory>
#include <sstream>

#include "protocol/edit_json.h"
#include "tests/protocol/earlier_journal.h"
#include "server/app/session_manager.h"
#include "server/app/session_state_json.h"
#include "server/store/sqlite_store.h"

namespace flexi::server {
namespace {

using nlohmann::json;

const MeshSize kMesh{100, 162};  // the 10 x 10 vertex grid of LiveGrid

SessionState applyOk(const SessionState& s, const json& edit, std::string* created = nullptr) {
  auto r = applyEdit(s, edit, kMesh);
  EXPECT_TRUE(r.hasValue()) << edit.dump() << ": " << r.status().toString();
  if (!r) return s;
  if (created) *created = r->created;
  return r->state;
}

std::string error(const SessionState& s, const json& edit) {
  auto r = applyEdit(s, edit, kMesh, {2, 3});
  EXPECT_FALSE(r.hasValue()) << edit.dump();
  return r ? std::string() : r.status().message();
}

TEST(SessionState, EditsCreateStickersAndConstraintsWithUniqueIds) {
  SessionState s;
  std::string sticker, c1, c2;
  s = applyOk(s, {{"op", "add_sticker"}, {"image", "abc"}, {"mode", "similarity"}}, &sticker);
  EXPECT_EQ(sticker, "s1");
  s = applyOk(s, {{"op", "add_constraint"}, {"sticker", "s1"}, {"mesh", {{"vertex", 7}}}, {"image", {10.5, 20}}}, &c1);
  s = applyOk(s,
            {{"op", "add_constraint"},
             {"sticker", "s1"},
             {"mesh", {{"face", 3}, {"bary", {0.2, 0.3, 0.5}}}},
             {"image", {1, 2}}},
            &c2);
  EXPECT_EQ(c1, "c2");
  EXPECT_EQ(c2, "c3");
  ASSERT_EQ(s.stickers.size(), 1u);
  EXPECT_EQ(s.stickers[0].mode, MappingMode::kSimilarity);
  ASSERT_EQ(s.stickers[0].constraints.size(), 2u);
  EXPECT_EQ(s.stickers[0].constraints[1].constraint.mesh.face, 3);
  // Moving in the image keeps the mesh point, and the other way round.
  s = applyOk(s, {{"op", "move_constraint"}, {"sticker", "s1"}, {"constraint", "c2"}, {"image", {50, 60}}});
  EXPECT_EQ(s.stickers[0].constraints[0].constraint.image, Eigen::Vector2d(50, 60));
  EXPECT_EQ(s.stickers[0].constraints[0].constraint.mesh.vertex, 7);
  s = applyOk(s, {{"op", "move_constraint"}, {"sticker", "s1"}, {"constraint", "c2"}, {"mesh", {{"vertex", 9}}}});
  EXPECT_EQ(s.stickers[0].constraints[0].constraint.mesh.vertex, 9);
  EXPECT_EQ(s.stickers[0].constraints[0].constraint.image, Eigen::Vector2d(50, 60));
  // Deleted ids are never given again.
  s = applyOk(s, {{"op", "delete_constraint"}, {"sticker", "s1"}, {"constraint", "c3"}});
  std::string c4;
  s = applyOk(s, {{"op", "add_constraint"}, {"sticker", "s1"}, {"mesh", {{"vertex", 1}}}, {"image", {0, 0}}}, &c4);
  EXPECT_EQ(c4, "c4");
  // Options and order.
  std::string second;
  s = applyOk(s, {{"op", "add_sticker"}, {"image", "def"}, {"name", "back"}}, &second);
  s = applyOk(s, {{"op", "update_sticker"}, {"sticker", "s1"}, {"dbuffer", false}, {"cull_cos", 0.3}, {"mask", "m"}});
  EXPECT_FALSE(s.stickers[0].use_dbuffer);
  EXPECT_DOUBLE_EQ(s.stickers[0].local.min_cos, 0.3);
  EXPECT_EQ(s.stickers[0].mask, "m");
  s = applyOk(s, {{"op", "move_sticker"}, {"sticker", second}, {"index", 0}});
  EXPECT_EQ(s.stickers[0].id, second);
  s = applyOk(s, {{"op", "update_sticker"}, {"sticker", "s1"}, {"mask", nullptr}});
  EXPECT_TRUE(s.stickers[1].mask.empty());
  s = applyOk(s, {{"op", "remove_sticker"}, {"sticker", "s1"}});
  ASSERT_EQ(s.stickers.size(), 1u);
  EXPECT_EQ(s.stickers[0].name, "back");
}

// A live session on the 10 x 10 grid (kMesh) with error()'s limits (2 stickers, 3 constraints per
// sticker), in a SessionManager on a SQLite store in a temp dir: edits go through
// LiveSession::edit, the path REST and the WebSocket take (validation, journal, history).
class LiveGrid {
 public:
  LiveGrid()
      : dir_(std::filesystem::temp_directory_path() /
             ("flexi_state_" + std::to_string(::getpid()) + "_" +
              ::testing::UnitTest::GetInstance()->current_test_info()->name())) {
    std::filesystem::remove_all(dir_);
  }
  ~LiveGrid() {
    session_.reset();
    manager_.reset();
    std::filesystem::remove_all(dir_);
  }
  void start() {
    auto store = openSqliteStore(dir_.string());
    ASSERT_TRUE(store.hasValue()) << store.status().toString();
    ManagerOptions o;
    o.texturing.atlas_size = 256;
    o.texturing.renderer.kind = render::RendererKind::kCpu;
    o.limits = {2, 3};
    manager_ = std::make_unique<SessionManager>(std::move(store).value(), o);
    std::ostringstream obj;
    for (int y = 0; y < 10; ++y)
      for (int x = 0; x < 10; ++x) obj << "v " << x * 0.1 << ' ' << y * 0.1 << " 0\n";
    for (int y = 0; y < 9; ++y)
      for (int x = 0; x < 9; ++x) {
        const int i = y * 10 + x + 1;  // OBJ indices start at 1
        obj << "f " << i << ' ' << i + 1 << ' ' << i + 11 << "\nf " << i << ' ' << i + 11 << ' ' << i + 10 << '\n';
      }
    auto s = manager_->create(obj.str(), "obj");
    ASSERT_TRUE(s.hasValue()) << s.status().toString();
    session_ = *s;
    ASSERT_EQ(session_->describe()["mesh"]["faces"], kMesh.faces);
    ASSERT_EQ(session_->describe()["mesh"]["vertices"], kMesh.vertices);
  }
  void ok(const json& edit) {
    auto r = session_->edit(edit);
    EXPECT_TRUE(r.hasValue()) << edit.dump() << ": " << r.status().toString();
  }
  /// `edit` is refused by applyEdit and by the session, both messages containing `needle`, and the
  /// session's revision and state are what they were.
  void refused(const json& edit, const std::string& needle) {
    SCOPED_TRACE(edit.dump());
    const uint64_t revision = session_->revision();
    const json state = toJson(session_->state());
    const std::string pure = error(session_->state(), edit);
    EXPECT_NE(pure.find(needle), std::string::npos) << "applyEdit: \"" << pure << "\" lacks \"" << needle << "\"";
    auto r = session_->edit(edit);
    ASSERT_FALSE(r.hasValue()) << "the session accepted it";
    EXPECT_NE(r.status().message().find(needle), std::string::npos)
        << "the session: \"" << r.status().message() << "\" lacks \"" << needle << "\"";
    EXPECT_EQ(session_->revision(), revision) << "a refused edit took a revision";
    EXPECT_EQ(toJson(session_->state()), state) << "a refused edit changed the state";
  }
  SessionState state() const { return session_->state(); }

 private:
  std::filesystem::path dir_;
  std::unique_ptr<SessionManager> manager_;
  std::shared_ptr<LiveSession> session_;
};

TEST(SessionState, BadEditsNameTheProblemAndChangeNothing) {
  LiveGrid live;
  ASSERT_NO_FATAL_FAILURE(live.start());
  live.ok({{"op", "add_sticker"}, {"image", "abc"}});
  live.refused(json::array(), "JSON object");
  live.refused({{"op", "explode"}}, "unknown op \"explode\"");
  live.refused({{"op", 3}}, "op");
  live.refused({{"op", "add_sticker"}}, "image: required");
  live.refused({{"op", "add_sticker"}, {"image", "x"}, {"colour", 1}}, "unknown field \"colour\"");
  live.refused({{"op", "add_sticker"}, {"image", "x"}, {"mode", "cubist"}}, "mode");
  live.refused({{"op", "remove_sticker"}, {"sticker", "s9"}}, "no sticker \"s9\"");
  const json c = {{"op", "add_constraint"}, {"sticker", "s1"}, {"image", {1, 2}}};
  json far = c;
  far["mesh"] = {{"vertex", 100}};
  live.refused(far, "vertex 100 does not exist");
  json face = c;
  face["mesh"] = {{"face", 162}, {"bary", {1, 0, 0}}};
  live.refused(face, "face 162 does not exist");
  json bary = c;
  bary["mesh"] = {{"face", 1}, {"bary", {0.5, 0.1, 0.1}}};
  live.refused(bary, "sum to 1");
  json text = c;
  text["mesh"] = {{"vertex", 1}};
  text["image"] = {"a", 2};
  live.refused(text, "image");
  live.refused({{"op", "move_constraint"}, {"sticker", "s1"}, {"constraint", "c7"}, {"image", {1, 1}}},
               "no constraint \"c7\"");
  live.refused({{"op", "update_sticker"}, {"sticker", "s1"}, {"cull_cos", 1.0}}, "cull_cos");
  live.refused({{"op", "move_sticker"}, {"sticker", "s1"}, {"index", 5}}, "index");
  // Limits (2 stickers, 3 constraints).
  live.ok({{"op", "add_sticker"}, {"image", "b"}});
  live.refused({{"op", "add_sticker"}, {"image", "c"}}, "at most 2 stickers");
  json ok = c;
  ok["mesh"] = {{"vertex", 1}};
  for (int k = 0; k < 3; ++k) live.ok(ok);
  live.refused(ok, "at most 3 constraints");
  EXPECT_EQ(live.state().stickers.size(), 2u);
  EXPECT_EQ(live.state().stickers[0].constraints.size(), 3u);
}

TEST(SessionState, AnInvalidEditIsRefusedAsSuchEvenAtALimit) {
  // At its limits a session still says what is wrong with a bad edit (422) rather than "too many"
  // (413): the limit only refuses edits that would otherwise be applied.
  SessionState full = applyOk({}, {{"op", "add_sticker"}, {"image", "a"}});
  full = applyOk(full, {{"op", "add_sticker"}, {"image", "b"}});
  for (int k = 0; k < 3; ++k)
    full = applyOk(full, {{"op", "add_constraint"}, {"sticker", "s1"}, {"mesh", {{"vertex", k}}}, {"image", {1, 2}}});
  auto far = applyEdit(full, {{"op", "add_constraint"}, {"sticker", "s1"}, {"mesh", {{"vertex", 100}}}, {"image", {1, 2}}},
                       kMesh, {2, 3});
  ASSERT_FALSE(far);
  EXPECT_EQ(far.status().code(), StatusCode::kInvalidArgument) << far.status().toString();
  EXPECT_NE(far.status().message().find("vertex 100 does not exist"), std::string::npos);
  auto bad_mode = applyEdit(full, {{"op", "add_sticker"}, {"image", "c"}, {"mode", "cubist"}}, kMesh, {2, 3});
  ASSERT_FALSE(bad_mode);
  EXPECT_EQ(bad_mode.status().code(), StatusCode::kInvalidArgument);
  auto no_image = applyEdit(full, {{"op", "add_sticker"}}, kMesh, {2, 3});
  ASSERT_FALSE(no_image);
  EXPECT_EQ(no_image.status().code(), StatusCode::kInvalidArgument);
  // Valid ones at the limit are the 413s.
  auto more = applyEdit(full, {{"op", "add_constraint"}, {"sticker", "s1"}, {"mesh", {{"vertex", 9}}}, {"image", {1, 2}}},
                        kMesh, {2, 3});
  ASSERT_FALSE(more);
  EXPECT_EQ(more.status().code(), StatusCode::kResourceExhausted);
  auto third = applyEdit(full, {{"op", "add_sticker"}, {"image", "c"}}, kMesh, {2, 3});
  ASSERT_FALSE(third);
  EXPECT_EQ(third.status().code(), StatusCode::kResourceExhausted);
}

TEST(SessionState, JsonRoundTripAndReplayAreExact) {
  const std::vector<json> edits = {
      {{"op", "add_sticker"}, {"image", "p1"}, {"local_cull", false}},
      {{"op", "add_constraint"}, {"sticker", "s1"}, {"mesh", {{"vertex", 4}}}, {"image", {0.1, 1e-7}}},
      {{"op", "add_constraint"}, {"sticker", "s1"}, {"mesh", {{"face", 2}, {"bary", {0.25, 0.25, 0.5}}}}, {"image", {3, 4}}},
      {{"op", "move_constraint"}, {"sticker", "s1"}, {"constraint", "c2"}, {"image", {1.0 / 3.0, 2.0 / 3.0}}},
  };
  SessionState a, b;
  for (const json& e : edits) a = applyOk(a, e);
  for (const json& e : edits) b = applyOk(b, json::parse(e.dump()));  // as read back from a journal
  EXPECT_EQ(toJson(a), toJson(b));
  auto back = sessionStateFromJson(json::parse(toJson(a).dump()));
  ASSERT_TRUE(back.hasValue()) << back.status().toString();
  EXPECT_EQ(toJson(*back), toJson(a));
  EXPECT_EQ(back->stickers[0].constraints[0].constraint.image.x(), 1.0 / 3.0);  // doubles survive exactly
  EXPECT_FALSE(sessionStateFromJson(json::array()).hasValue());
  EXPECT_FALSE(sessionStateFromJson({{"stickers", {{{"id", 1}}}}, {"next_id", 2}}).hasValue());
}

TEST(SessionState, HistoryUndoesAndRedoesAndCountsRevisions) {
  EditHistory h;
  EXPECT_FALSE(h.undo());
  EXPECT_EQ(h.revision(), 0u);
  SessionState one = applyOk({}, {{"op", "add_sticker"}, {"image", "a"}});
  SessionState two = applyOk(one, {{"op", "add_sticker"}, {"image", "b"}});
  h.push(one);
  h.push(two);
  EXPECT_EQ(h.revision(), 2u);
  ASSERT_TRUE(h.undo());
  EXPECT_EQ(h.current().stickers.size(), 1u);
  EXPECT_EQ(h.revision(), 3u);
  ASSERT_TRUE(h.redo());
  EXPECT_EQ(h.current().stickers.size(), 2u);
  EXPECT_FALSE(h.redo());
  ASSERT_TRUE(h.undo());
  h.push(applyOk(one, {{"op", "remove_sticker"}, {"sticker", "s1"}}));  // a new edit drops the redo
  EXPECT_FALSE(h.redo());
  EXPECT_EQ(h.current().stickers.size(), 0u);
  EXPECT_EQ(h.revision(), 6u);
  EditHistory bounded({}, 3);
  for (int k = 0; k < 10; ++k) bounded.push(one);
  int undos = 0;
  while (bounded.undo()) ++undos;
  EXPECT_EQ(undos, 2);
}


// The moves of one drag gesture (move_constraint with the same "drag" id on the same constraint)
// are one undo step; another gesture, another constraint, a move without an id or an undo in
// between start a new step. Every move is a revision all the same.
TEST(SessionState, MovesOfOneDragGestureAreOneUndoStep) {
  SessionState s = applyOk({}, {{"op", "add_sticker"}, {"image", "a"}});
  s = applyOk(s, {{"op", "add_constraint"}, {"sticker", "s1"}, {"mesh", {{"vertex", 1}}}, {"image", {0, 0}}});
  s = applyOk(s, {{"op", "add_constraint"}, {"sticker", "s1"}, {"mesh", {{"vertex", 2}}}, {"image", {5, 5}}});
  EditHistory h(s);
  auto move = [&](const char* constraint, double x, const char* drag) {
    json edit = {{"op", "move_constraint"}, {"sticker", "s1"}, {"constraint", constraint}, {"image", {x, 1.0}}};
    if (drag) edit["drag"] = drag;
    auto r = applyEdit(h.current(), edit, kMesh);
    ASSERT_TRUE(r) << r.status().toString();
    EXPECT_EQ(r->merge_key.empty(), drag == nullptr);
    h.push(std::move(r->state), r->merge_key);
  };
  auto x = [&](size_t c) { return h.current().stickers[0].constraints[c].constraint.image.x(); };
  for (int k = 1; k <= 5; ++k) move("c2", 10.0 * k, "g1");
  EXPECT_EQ(h.revision(), 5u);
  EXPECT_EQ(x(0), 50.0);
  ASSERT_TRUE(h.undo());  // the whole gesture
  EXPECT_EQ(x(0), 0.0);
  EXPECT_FALSE(h.canUndo());
  ASSERT_TRUE(h.redo());
  EXPECT_EQ(x(0), 50.0);
  move("c2", 60, "g1");  // after redo: the same id starts a new step
  ASSERT_TRUE(h.undo());
  EXPECT_EQ(x(0), 50.0);
  move("c2", 70, "g2");
  move("c3", 80, "g2");  // same id, other constraint: a new step
  move("c3", 90, nullptr);
  move("c3", 95, nullptr);  // without ids every move is its own step
  EXPECT_EQ(x(1), 95.0);
  ASSERT_TRUE(h.undo());
  EXPECT_EQ(x(1), 90.0);
  ASSERT_TRUE(h.undo());
  EXPECT_EQ(x(1), 80.0);
  ASSERT_TRUE(h.undo());
  EXPECT_EQ(x(1), 5.0);
  EXPECT_EQ(x(0), 70.0);
  ASSERT_TRUE(h.undo());
  EXPECT_EQ(x(0), 50.0);
  // Bad ids.
  const json base = {{"op", "move_constraint"}, {"sticker", "s1"}, {"constraint", "c2"}, {"image", {1, 1}}};
  json bad = base;
  bad["drag"] = "";
  EXPECT_EQ(error(s, bad), "drag: a drag id is 1 to 64 bytes");
  bad["drag"] = std::string(65, 'd');
  EXPECT_EQ(error(s, bad), "drag: a drag id is 1 to 64 bytes");
  bad["drag"] = 3;
  EXPECT_EQ(error(s, bad), "drag: expected a string");
}

// A journal the server wrote before edits were typed, and the snapshot it wrote of the history it
// built (tests/protocol/earlier_journal.h): replayed the way SessionManager loads a session
// (decode, prepare, commit), it builds the same history bit for bit, and today's server journals
// the same lines.
TEST(EditHistory, JournalsOfEarlierServersReplayToTheSameHistory) {
  const std::vector<std::string>& journal = flexi::test::kEarlierJournal;
  const std::string& snapshot = flexi::test::kEarlierJournalSnapshot;
  EditHistory h;
  for (const std::string& line : journal) {
    auto edit = protocol::editFromJson(json::parse(line));
    ASSERT_TRUE(edit) << line << ": " << edit.status().toString();
    auto prepared = h.prepare(*edit, kMesh);
    ASSERT_TRUE(prepared) << line << ": " << prepared.status().toString();
    EXPECT_EQ(protocol::toJson(prepared->edit).dump(), line);
    h.commit(std::move(prepared).value());
  }
  EXPECT_EQ(h.revision(), journal.size());
  EXPECT_EQ(toSnapshotJson(h).dump(), snapshot);
}

// Undo and redo are the history's: applied to a state alone they are refused, not ignored.
TEST(SessionState, UndoAndRedoAreNotEditsOfAState) {
  const SessionState s = applyOk({}, {{"op", "add_sticker"}, {"image", "a"}});
  for (const protocol::EditOp& op : {protocol::EditOp(protocol::Undo{}), protocol::EditOp(protocol::Redo{})}) {
    auto r = applyEdit(s, op, kMesh);
    ASSERT_FALSE(r.hasValue());
    EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument);
    EXPECT_NE(r.status().message().find("is the history's"), std::string::npos) << r.status().message();
  }
}

// A decoded edit still meets the state: the errors that need it come from applyEdit.
TEST(SessionState, TypedEditsAreCheckedAgainstTheState) {
  SessionState s = applyOk({}, {{"op", "add_sticker"}, {"image", "a"}});
  s = applyOk(s, {{"op", "add_constraint"}, {"sticker", "s1"}, {"mesh", {{"vertex", 1}}}, {"image", {0, 0}}});
  auto err = [&](const protocol::EditOp& op) {
    auto r = applyEdit(s, op, kMesh, {1, 1});
    return r ? std::string("accepted") : r.status().message();
  };
  EXPECT_EQ(err(protocol::RemoveSticker{"s9"}), "sticker: no sticker \"s9\" in this session");
  EXPECT_EQ(err(protocol::DeleteConstraint{"s1", "c7"}), "constraint: no constraint \"c7\" in sticker \"s1\"");
  EXPECT_EQ(err(protocol::MoveSticker{"s1", 1}), "index: must be in [0, 1)");
  EXPECT_EQ(err(protocol::MoveSticker{"s1", -1}), "index: must be in [0, 1)");
  EXPECT_EQ(err(protocol::AddSticker{"b", {}}), "a session holds at most 1 stickers");
  EXPECT_EQ(err(protocol::AddConstraint{"s1", SurfacePoint::atVertex(2), Eigen::Vector2d(1, 1)}),
            "a sticker holds at most 1 constraints");
  EXPECT_EQ(err(protocol::AddConstraint{"s1", SurfacePoint::atVertex(100), Eigen::Vector2d(1, 1)}),
            "mesh.vertex: vertex 100 does not exist (the mesh has 100)");
  protocol::MoveConstraint far{"s1", "c2", SurfacePoint::inFace(162, Eigen::Vector3d(1, 0, 0)), std::nullopt, ""};
  EXPECT_EQ(err(far), "mesh.face: face 162 does not exist (the mesh has 162)");
  // A refused edit left the state as it was; an accepted one renormalizes the point as used.
  protocol::MoveConstraint in_face{"s1", "c2", SurfacePoint::inFace(3, Eigen::Vector3d(0.5, 0.5, 1e-7)), std::nullopt,
                                   ""};
  auto moved = applyEdit(s, in_face, kMesh);
  ASSERT_TRUE(moved) << moved.status().toString();
  const Eigen::Vector3d used = moved->state.stickers[0].constraints[0].constraint.mesh.bary;
  EXPECT_EQ(used, protocol::normalizedBary(Eigen::Vector3d(0.5, 0.5, 1e-7)));
  EXPECT_EQ(s.stickers[0].constraints[0].constraint.mesh.vertex, 1);
}

}  // namespace
}  // namespace flexi::server
