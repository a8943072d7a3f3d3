// The engine of one session (server/app/texturing_session.h): incremental edits paint exactly what
// a fresh engine paints for the same state, problems of a sticker stay with that sticker.
#include "server/app/texturing_session.h"

#include <gtest/gtest.h>

#include <map>

#include "core/image/image_convert.h"
#include "core/image/image_io.h"
#include "core/io/mesh_reader.h"
#include "core/paint/atlas_painter.h"
#include "core/render/cpu/cpu_renderer.h"
#include "core/synthetic/photo_render.h"
#include "core/synthetic/photo_scene.h"
#include "core/synthetic/procedural_texture.h"
#include "protocol/constraints_json.h"

namespace flexi::server {
namespace {

using nlohmann::json;

struct Fixture {
  PhotoScene scene;
  std::map<std::string, std::string> assets;
  AssetLoader loader() const {
    return [this](const std::string& id) -> Expected<std::string> {
      auto it = assets.find(id);
      if (it == assets.end()) return invalidArgument("no asset " + id);
      return it->second;
    };
  }
};

const Fixture& fixture() {
  static Fixture* f = [] {
    auto* x = new Fixture;
    PhotoSceneOptions o;
    o.segments = 48;
    o.stacks = 24;
    x->scene = makePhotoScene(o);
    const MipPyramid texture = MipPyramid::build(makeProceduralTexture({.width = 256, .height = 128}));
    auto photo = SyntheticPhoto::render(x->scene.object, x->scene.model.uvs, x->scene.model.face_uvs, texture,
                                        x->scene.camera, {x->scene.image_width / 2, x->scene.image_height / 2, 1});
    // Half-size photo: the camera's pixels scale by 1/2 (the constraints below follow).
    if (!photo) std::abort();
    auto png = encodeImage(toImage8(photo->image()));
    if (!png) std::abort();
    x->assets["photo"] = std::string(png->begin(), png->end());
    x->assets["garbage"] = "this is not an image";
    return x;
  }();
  return *f;
}

TexturingOptions options() {
  TexturingOptions o;
  o.atlas_size = 256;
  o.renderer.kind = render::RendererKind::kCpu;
  return o;
}

// The scene's constraints as edits on sticker s1 (image positions halved with the photo).
SessionState stateWithConstraints(int count) {
  const Fixture& f = fixture();
  SessionState s;
  s = applyEdit(s, {{"op", "add_sticker"}, {"image", "photo"}}, {1 << 20, 1 << 20})->state;
  for (int k = 0; k < count; ++k) {
    const Constraint& c = f.scene.constraints[k];
    s = applyEdit(s,
                  {{"op", "add_constraint"},
                   {"sticker", "s1"},
                   {"mesh", {{"vertex", c.mesh.vertex}}},
                   {"image", {c.image.x() / 2, c.image.y() / 2}}},
                  {1 << 20, 1 << 20})
            ->state;
  }
  return s;
}

std::unique_ptr<TexturingSession> makeSession() {
  auto s = TexturingSession::create(fixture().scene.model, options(), fixture().loader());
  EXPECT_TRUE(s.hasValue()) << s.status().toString();
  return s ? std::move(s).value() : nullptr;
}

TEST(TexturingSession, PaintsWhatTheEngineAlonePaints) {
  auto session = makeSession();
  ASSERT_TRUE(session);
  const SessionState state = stateWithConstraints(12);
  auto frame = session->render(state);
  ASSERT_TRUE(frame.hasValue()) << frame.status().toString();
  ASSERT_EQ(frame->stickers.size(), 1u);
  EXPECT_TRUE(frame->stickers[0].painted) << frame->stickers[0].problem;
  EXPECT_EQ(frame->width, 256);
  EXPECT_GT(frame->painted_texels, 256 * 256 / 10);
  // The same with the engine's parts directly.
  const Fixture& f = fixture();
  std::vector<Constraint> cs;
  for (const ConstraintSpec& c : state.stickers[0].constraints) cs.push_back(c.constraint);
  auto mapping = computeMapping(f.scene.model, cs, state.stickers[0].mode);
  ASSERT_TRUE(mapping.hasValue());
  auto photo = readImageFromMemory(std::span<const uint8_t>(reinterpret_cast<const uint8_t*>(f.assets.at("photo").data()),
                                                            f.assets.at("photo").size()),
                                   "photo");
  ASSERT_TRUE(photo.hasValue());
  const MipPyramid pyramid = MipPyramid::build(std::move(photo).value());
  auto renderer = render::createCpuRenderer();
  const Atlas& atlas = session->atlas();
  const AtlasLayout layout{atlas.width, atlas.height, &atlas.uvs, &atlas.face_uvs};
  const StickerLayerInput in{&pyramid, &*mapping, true, {}};
  auto direct = paintAtlas(*renderer, f.scene.model, layout, {&in, 1});
  ASSERT_TRUE(direct.hasValue());
  EXPECT_EQ(direct->atlas.rgba, frame->atlas.rgba);
  // Preview frames are half the size.
  auto preview = session->render(state, true);
  ASSERT_TRUE(preview.hasValue());
  EXPECT_TRUE(preview->preview);
  EXPECT_EQ(preview->width, 128);
}

TEST(TexturingSession, IncrementalEditsEqualAFreshSessionAndAvoidFullSolves) {
  auto session = makeSession();
  ASSERT_TRUE(session);
  SessionState state = stateWithConstraints(10);
  ASSERT_TRUE(session->render(state).hasValue());
  EXPECT_EQ(session->fullConstraintSolves(), 1);
  const MeshSize mesh = session->meshSize();
  auto edit = [&](const json& e) {
    auto r = applyEdit(state, e, mesh);
    ASSERT_TRUE(r.hasValue()) << r.status().toString();
    state = r->state;
    auto frame = session->render(state, true);
    ASSERT_TRUE(frame.hasValue()) << frame.status().toString();
    EXPECT_TRUE(frame->stickers[0].painted) << frame->stickers[0].problem;
  };
  // A drag (image side), a mesh-side move, an addition and a deletion: none needs all columns.
  for (int step = 1; step <= 4; ++step)
    edit({{"op", "move_constraint"}, {"sticker", "s1"}, {"constraint", "c4"}, {"image", {300.0 + 5 * step, 200.0}}});
  edit({{"op", "move_constraint"}, {"sticker", "s1"}, {"constraint", "c6"}, {"mesh", {{"vertex", 700}}}});
  const Constraint& extra = fixture().scene.constraints[10];
  edit({{"op", "add_constraint"},
        {"sticker", "s1"},
        {"mesh", {{"vertex", extra.mesh.vertex}}},
        {"image", {extra.image.x() / 2, extra.image.y() / 2}}});
  edit({{"op", "delete_constraint"}, {"sticker", "s1"}, {"constraint", "c3"}});
  EXPECT_EQ(session->fullConstraintSolves(), 1);
  auto incremental = session->render(state);
  ASSERT_TRUE(incremental.hasValue());
  auto fresh = makeSession();
  ASSERT_TRUE(fresh);
  auto reference = fresh->render(state);
  ASSERT_TRUE(reference.hasValue());
  // Same state, same pixels (the solver's incremental updates agree with a fresh solve to 1e-9 px).
  int64_t differ = 0;
  for (size_t k = 0; k < reference->atlas.rgba.size(); ++k)
    differ += std::abs(int(reference->atlas.rgba[k]) - int(incremental->atlas.rgba[k])) > 1;
  EXPECT_EQ(differ, 0);
}

TEST(TexturingSession, ASickStickerIsReportedAndTheOthersStillPaint) {
  auto session = makeSession();
  ASSERT_TRUE(session);
  SessionState state = stateWithConstraints(12);
  const MeshSize mesh = session->meshSize();
  state = applyEdit(state, {{"op", "add_sticker"}, {"image", "garbage"}}, mesh)->state;  // s14
  state = applyEdit(state, {{"op", "add_sticker"}, {"image", "photo"}}, mesh)->state;    // s15: no constraints
  state = applyEdit(state, {{"op", "add_sticker"}, {"image", "missing"}}, mesh)->state;  // s16
  auto frame = session->render(state);
  ASSERT_TRUE(frame.hasValue()) << frame.status().toString();
  ASSERT_EQ(frame->stickers.size(), 4u);
  EXPECT_TRUE(frame->stickers[0].painted);
  EXPECT_FALSE(frame->stickers[1].painted);
  EXPECT_NE(frame->stickers[1].problem.find("photo"), std::string::npos) << frame->stickers[1].problem;
  EXPECT_FALSE(frame->stickers[2].painted);
  EXPECT_NE(frame->stickers[2].problem.find("needs at least 3 constraints"), std::string::npos)
      << frame->stickers[2].problem;
  EXPECT_NE(frame->stickers[3].problem.find("no asset missing"), std::string::npos) << frame->stickers[3].problem;
  EXPECT_GT(frame->painted_texels, 256 * 256 / 10);
  // Removing the sick ones and exporting works.
  for (const char* id : {"s14", "s15", "s16"})
    state = applyEdit(state, {{"op", "remove_sticker"}, {"sticker", id}}, mesh)->state;
  auto glb = session->exportGlb(state);
  ASSERT_TRUE(glb.hasValue()) << glb.status().toString();
  auto back = readMeshFromMemory(std::string_view(reinterpret_cast<const char*>(glb->data()), glb->size()), "glb");
  ASSERT_TRUE(back.hasValue()) << back.status().toString();
  EXPECT_EQ(back->numFaces(), fixture().scene.model.numFaces());
  EXPECT_TRUE(back->hasUVs());
  EXPECT_NE(session->mapping("s1"), nullptr);
  EXPECT_EQ(session->mapping("s14"), nullptr);
}

}  // namespace
}  // namespace flexi::server
