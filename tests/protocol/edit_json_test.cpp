// Edit messages as typed edits (protocol/edit_json.h): every op decodes to its fields, every
// error that needs no session is found here with the message clients see, and the journal's form
// reads back to the same edit and keeps the text earlier servers stored.
#include "protocol/edit_json.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "tests/protocol/earlier_journal.h"

namespace flexi::protocol {
namespace {

using nlohmann::json;
namespace fs = std::filesystem;
const fs::path kEdits = fs::path(FLEXI_PROTOCOL_DIR) / "examples" / "edits";

std::string slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

Edit decoded(const json& j) {
  auto e = editFromJson(j);
  EXPECT_TRUE(e.hasValue()) << j.dump() << ": " << e.status().toString();
  return e ? *e : Edit{};
}

std::string errorOf(const json& j) {
  auto e = editFromJson(j);
  return e ? "accepted" : e.status().message();
}

TEST(EditJson, EveryValidExampleRoundTripsThroughTheJournalForm) {
  int n = 0;
  for (const auto& f : fs::directory_iterator(kEdits / "valid")) {
    const json sent = json::parse(slurp(f.path()));
    const Edit e = decoded(sent);
    const json journal = toJson(e);
    // The same fields and values as sent (nlohmann compares 300.0 and 300 as equal numbers).
    EXPECT_EQ(journal, sent) << f.path().filename();
    auto back = editFromJson(journal);
    ASSERT_TRUE(back.hasValue()) << back.status().toString();
    EXPECT_EQ(*back, e) << f.path().filename();
    EXPECT_EQ(toJson(*back).dump(), journal.dump()) << f.path().filename();
    ++n;
  }
  EXPECT_GE(n, 18);
}

TEST(EditJson, EveryOpDecodesToItsFields) {
  const Edit add = decoded({{"op", "add_sticker"},
                            {"image", "photo"},
                            {"name", "Label"},
                            {"mask", "m"},
                            {"mode", "similarity"},
                            {"dbuffer", false},
                            {"local_cull", true},
                            {"cull_cos", 0.25},
                            {"request", "r1"}});
  EXPECT_EQ(add.request, "r1");
  ASSERT_TRUE(std::holds_alternative<AddSticker>(add.op));
  const AddSticker& a = std::get<AddSticker>(add.op);
  EXPECT_EQ(a.image, "photo");
  EXPECT_EQ(a.options.name, "Label");
  EXPECT_EQ(a.options.mask, std::optional<std::string>("m"));
  EXPECT_EQ(a.options.mode, MappingMode::kSimilarity);
  EXPECT_EQ(a.options.dbuffer, false);
  EXPECT_EQ(a.options.local_cull, true);
  EXPECT_EQ(a.options.cull_cos, 0.25);

  // Absent options stay absent; "mask": null is a cleared mask, not an absent one.
  const Edit update = decoded({{"op", "update_sticker"}, {"sticker", "s1"}, {"mask", nullptr}});
  ASSERT_TRUE(std::holds_alternative<UpdateSticker>(update.op));
  const UpdateSticker& u = std::get<UpdateSticker>(update.op);
  EXPECT_EQ(u.sticker, "s1");
  ASSERT_TRUE(u.options.mask.has_value());
  EXPECT_FALSE(u.options.mask->has_value());
  EXPECT_FALSE(u.options.name || u.options.mode || u.options.dbuffer || u.options.local_cull || u.options.cull_cos);
  EXPECT_TRUE(update.request.empty());

  EXPECT_EQ(decoded({{"op", "remove_sticker"}, {"sticker", "s2"}}).op, EditOp(RemoveSticker{"s2"}));
  EXPECT_EQ(decoded({{"op", "move_sticker"}, {"sticker", "s2"}, {"index", 0}}).op, EditOp(MoveSticker{"s2", 0}));
  // The paint-order range is the session's: a negative index decodes and is refused where applied.
  EXPECT_EQ(decoded({{"op", "move_sticker"}, {"sticker", "s2"}, {"index", -3}}).op, EditOp(MoveSticker{"s2", -3}));

  // A point in a face keeps its coordinates as sent (applying renormalizes them).
  const Edit ac = decoded({{"op", "add_constraint"},
                           {"sticker", "s1"},
                           {"mesh", {{"face", 4}, {"bary", {0.2, 0.3, 0.5000001}}}},
                           {"image", {10, 20.5}}});
  ASSERT_TRUE(std::holds_alternative<AddConstraint>(ac.op));
  const AddConstraint& c = std::get<AddConstraint>(ac.op);
  EXPECT_EQ(c.sticker, "s1");
  EXPECT_EQ(c.mesh.face, 4);
  EXPECT_FALSE(c.mesh.isVertex());
  EXPECT_EQ(c.mesh.bary, Eigen::Vector3d(0.2, 0.3, 0.5000001));
  EXPECT_EQ(c.image, Eigen::Vector2d(10, 20.5));
  EXPECT_EQ(normalizedBary(c.mesh.bary).sum(), 1.0);

  const Edit drag =
      decoded({{"op", "move_constraint"}, {"sticker", "s1"}, {"constraint", "c3"}, {"image", {1.5, 2}}, {"drag", "g"}});
  ASSERT_TRUE(std::holds_alternative<MoveConstraint>(drag.op));
  const MoveConstraint& m = std::get<MoveConstraint>(drag.op);
  EXPECT_EQ(m.constraint, "c3");
  EXPECT_FALSE(m.mesh.has_value());
  EXPECT_EQ(m.image, Eigen::Vector2d(1.5, 2));
  EXPECT_EQ(m.drag, "g");
  EXPECT_TRUE(m.isDrag());
  const Edit on_mesh =
      decoded({{"op", "move_constraint"}, {"sticker", "s1"}, {"constraint", "c3"}, {"mesh", {{"vertex", 9}}}});
  const MoveConstraint& mm = std::get<MoveConstraint>(on_mesh.op);
  ASSERT_TRUE(mm.mesh.has_value());
  EXPECT_EQ(mm.mesh->vertex, 9);
  EXPECT_FALSE(mm.image.has_value());
  EXPECT_FALSE(mm.isDrag());
  EXPECT_TRUE(mm.drag.empty());

  EXPECT_EQ(decoded({{"op", "delete_constraint"}, {"sticker", "s1"}, {"constraint", "c4"}}).op,
            EditOp(DeleteConstraint{"s1", "c4"}));
  EXPECT_EQ(decoded({{"op", "undo"}}).op, EditOp(Undo{}));
  const Edit redo = decoded({{"op", "redo"}, {"request", "x"}});
  EXPECT_EQ(redo.op, EditOp(Redo{}));
  EXPECT_EQ(redo.request, "x");
  EXPECT_STREQ(opName(EditOp(MoveConstraint{})), "move_constraint");
  EXPECT_STREQ(opName(EditOp(Redo{})), "redo");
}

// Every error the decoding finds, with the exact message REST and the WebSocket pass on.
TEST(EditJson, ErrorsNameTheField) {
  const std::string long_id(65, 'x');
  const std::vector<std::pair<json, std::string>> cases = {
      {json::array(), "an edit is a JSON object with a string \"op\""},
      {json("add_sticker"), "an edit is a JSON object with a string \"op\""},
      {{{"image", "p"}}, "an edit is a JSON object with a string \"op\""},
      {{{"op", 3}}, "an edit is a JSON object with a string \"op\""},
      {{{"op", "paint"}}, "op: unknown op \"paint\""},
      {{{"op", "undo"}, {"request", ""}}, "request: a request id is 1 to 64 bytes"},
      {{{"op", "undo"}, {"request", long_id}}, "request: a request id is 1 to 64 bytes"},
      {{{"op", "undo"}, {"request", 7}}, "request: a request id is 1 to 64 bytes"},
      // The request id's form is checked first, whatever else is wrong.
      {{{"op", "paint"}, {"request", 7}}, "request: a request id is 1 to 64 bytes"},
      {{{"op", "undo"}, {"x", 1}}, "undo takes no fields"},
      {{{"op", "redo"}, {"request", "r"}, {"x", 1}}, "redo takes no fields"},
      {{{"op", "add_sticker"}}, "image: required field missing"},
      {{{"op", "add_sticker"}, {"image", 5}}, "image: expected a string"},
      {{{"op", "add_sticker"}, {"image", ""}}, "image: must name an uploaded image"},
      {{{"op", "add_sticker"}, {"image", "p"}, {"opacity", 1}}, "unknown field \"opacity\" for op \"add_sticker\""},
      {{{"op", "add_sticker"}, {"image", "p"}, {"name", 1}}, "name: expected a string"},
      {{{"op", "add_sticker"}, {"image", "p"}, {"name", std::string(201, 'n')}}, "name: longer than 200 bytes"},
      {{{"op", "add_sticker"}, {"image", "p"}, {"mask", 1}}, "mask: expected an asset id or null"},
      {{{"op", "add_sticker"}, {"image", "p"}, {"mode", "cubist"}},
       "mode: expected one of affine, similarity, perspective, auto, global-affine, global-perspective, got "
       "\"cubist\""},
      {{{"op", "add_sticker"}, {"image", "p"}, {"mode", 3}},
       "mode: expected one of affine, similarity, perspective, auto, global-affine, global-perspective, got \"3\""},
      {{{"op", "update_sticker"}, {"sticker", "s1"}, {"dbuffer", "yes"}}, "dbuffer: expected true or false"},
      {{{"op", "update_sticker"}, {"sticker", "s1"}, {"local_cull", 1}}, "local_cull: expected true or false"},
      {{{"op", "update_sticker"}, {"sticker", "s1"}, {"cull_cos", "0.5"}}, "cull_cos: expected a number in [-1, 1)"},
      {{{"op", "update_sticker"}, {"sticker", "s1"}, {"cull_cos", 1}},
       "cull_cos: local culling threshold (cosine) must be in [-1, 1), got 1.000000"},
      {{{"op", "update_sticker"}, {"sticker", "s1"}, {"image", "p"}},
       "unknown field \"image\" for op \"update_sticker\""},
      {{{"op", "update_sticker"}}, "sticker: required field missing"},
      {{{"op", "remove_sticker"}, {"sticker", 1}}, "sticker: expected a string"},
      {{{"op", "remove_sticker"}, {"sticker", "s1"}, {"index", 0}},
       "unknown field \"index\" for op \"remove_sticker\""},
      {{{"op", "move_sticker"}, {"sticker", "s1"}}, "index: expected an integer"},
      {{{"op", "move_sticker"}, {"sticker", "s1"}, {"index", 1.5}}, "index: expected an integer"},
      {{{"op", "move_sticker"}, {"sticker", "s1"}, {"index", 1.0}}, "index: expected an integer"},
      {{{"op", "add_constraint"}, {"sticker", "s1"}, {"mesh", {{"vertex", 1}}}},
       "a constraint needs \"mesh\" and \"image\""},
      {{{"op", "add_constraint"}, {"sticker", "s1"}, {"image", {1, 2}}}, "a constraint needs \"mesh\" and \"image\""},
      {{{"op", "add_constraint"}, {"sticker", "s1"}, {"mesh", {{"vertex", 1}}}, {"image", {1, 2}}, {"id", "c9"}},
       "unknown field \"id\" for op \"add_constraint\""},
      {{{"op", "add_constraint"}, {"sticker", "s1"}, {"mesh", {{"vertex", -1}}}, {"image", {1, 2}}},
       "constraint.mesh.vertex: expected a non-negative integer, got -1"},
      {{{"op", "add_constraint"}, {"sticker", "s1"}, {"mesh", {{"vertex", 1}, {"face", 2}}}, {"image", {1, 2}}},
       "constraint.mesh: expected either {\"vertex\"} or {\"face\", \"bary\"}"},
      {{{"op", "add_constraint"},
        {"sticker", "s1"},
        {"mesh", {{"face", 2}, {"bary", {0.5, 0.5, 0.5}}}},
        {"image", {1, 2}}},
       "constraint.mesh.bary: must sum to 1 (within 1e-6), got 1.5"},
      {{{"op", "add_constraint"}, {"sticker", "s1"}, {"mesh", {{"vertex", 1}}}, {"image", {1, 2, 3}}},
       "constraint.image: expected an array [x, y] of 2 numbers, got [1,2,3]"},
      {{{"op", "move_constraint"}, {"sticker", "s1"}}, "constraint: required field missing"},
      {{{"op", "move_constraint"}, {"sticker", "s1"}, {"constraint", "c3"}},
       "move_constraint needs \"mesh\" or \"image\""},
      {{{"op", "move_constraint"}, {"sticker", "s1"}, {"constraint", "c3"}, {"mesh", nullptr}},
       "constraint.mesh: expected either {\"vertex\"} or {\"face\", \"bary\"}"},
      {{{"op", "move_constraint"}, {"sticker", "s1"}, {"constraint", "c3"}, {"image", {1, "y"}}},
       "constraint.image: expected an array [x, y] of 2 numbers, got [1,\"y\"]"},
      {{{"op", "move_constraint"}, {"sticker", "s1"}, {"constraint", "c3"}, {"image", {1, 2}}, {"drag", ""}},
       "drag: a drag id is 1 to 64 bytes"},
      {{{"op", "move_constraint"}, {"sticker", "s1"}, {"constraint", "c3"}, {"image", {1, 2}}, {"drag", long_id}},
       "drag: a drag id is 1 to 64 bytes"},
      {{{"op", "move_constraint"}, {"sticker", "s1"}, {"constraint", "c3"}, {"image", {1, 2}}, {"drag", 4}},
       "drag: expected a string"},
      {{{"op", "delete_constraint"}, {"sticker", "s1"}}, "constraint: required field missing"},
      {{{"op", "delete_constraint"}, {"sticker", "s1"}, {"constraint", 3}}, "constraint: expected a string"},
      {{{"op", "delete_constraint"}, {"sticker", "s1"}, {"constraint", "c3"}, {"image", {1, 2}}},
       "unknown field \"image\" for op \"delete_constraint\""},
  };
  for (const auto& [edit, message] : cases) {
    auto e = editFromJson(edit);
    ASSERT_FALSE(e.hasValue()) << edit.dump() << " was accepted";
    EXPECT_EQ(e.status().code(), StatusCode::kInvalidArgument) << edit.dump();
    EXPECT_EQ(e.status().message(), message) << edit.dump();
  }
}

TEST(EditJson, TheLimitsAreInclusive) {
  const std::string id64(kMaxRequestIdBytes, 'r'), drag64(kMaxDragIdBytes, 'g');
  EXPECT_EQ(decoded({{"op", "undo"}, {"request", id64}}).request, id64);
  EXPECT_EQ(errorOf({{"op", "undo"}, {"request", id64 + "r"}}), "request: a request id is 1 to 64 bytes");
  const Edit m =
      decoded({{"op", "move_constraint"}, {"sticker", "s"}, {"constraint", "c"}, {"image", {1, 2}}, {"drag", drag64}});
  EXPECT_EQ(std::get<MoveConstraint>(m.op).drag, drag64);
  // 200 bytes of UTF-8 (100 two-byte characters) pass; one byte more does not.
  std::string name;
  for (int i = 0; i < 100; ++i) name += "\xc3\xa9";
  EXPECT_EQ(std::get<AddSticker>(decoded({{"op", "add_sticker"}, {"image", "p"}, {"name", name}}).op).options.name,
            name);
  EXPECT_EQ(errorOf({{"op", "add_sticker"}, {"image", "p"}, {"name", name + "x"}}), "name: longer than 200 bytes");
  EXPECT_EQ(
      std::get<AddSticker>(decoded({{"op", "add_sticker"}, {"image", "p"}, {"cull_cos", -1}}).op).options.cull_cos,
      -1.0);
}

// The journal form writes back, byte for byte, every line a server before typed edits stored.
TEST(EditJson, TheJournalFormIsTheTextEarlierServersStored) {
  for (const std::string& line : flexi::test::kEarlierJournal) {
    const Edit e = decoded(json::parse(line));
    EXPECT_EQ(toJson(e).dump(), line);
  }
  EXPECT_EQ(flexi::test::kEarlierJournal.size(), 15u);
}

TEST(EditJson, IntegralNumbersAreWrittenAsIntegers) {
  // 300.0 from a client that spells it so is stored as 300: the same double when read back.
  const Edit e = decoded(json::parse(
      R"({"op": "move_constraint", "sticker": "s1", "constraint": "c3", "image": [300.0, -0.0], "mesh": {"face": 1, "bary": [1.0, 0, 0]}})"));
  EXPECT_EQ(
      toJson(e).dump(),
      R"({"constraint":"c3","image":[300,0],"mesh":{"bary":[1,0,0],"face":1},"op":"move_constraint","sticker":"s1"})");
  EXPECT_EQ(decoded(toJson(e)), e);
  // Beyond 2^53 a double is written as a double, which reads back exactly.
  const Edit far =
      decoded({{"op", "add_constraint"}, {"sticker", "s"}, {"mesh", {{"vertex", 0}}}, {"image", {1e300, 0.1}}});
  EXPECT_EQ(toJson(far)["image"][0].dump(), "1e+300");
  EXPECT_EQ(decoded(toJson(far)), far);
}

}  // namespace
}  // namespace flexi::protocol
