// The texturing pipeline (core/texturing/texturing_engine.h): incremental edits paint exactly what
// a fresh engine paints for the same state, problems of a sticker stay with that sticker.
#include "core/texturing/texturing_engine.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <map>

#include "core/image/image_convert.h"
#include "core/image/image_io.h"
#include "core/io/mesh_reader.h"
#include "core/paint/atlas_painter.h"
#include "core/render/cpu/cpu_renderer.h"
#include "core/synthetic/photo_render.h"
#include "core/synthetic/photo_scene.h"
#include "core/synthetic/procedural_texture.h"

namespace flexi {
namespace {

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

// Sticker s1 on the photo with the scene's first `count` constraints c1..cN (image positions
// halved with the photo).
std::vector<StickerSpec> stickersWithConstraints(int count) {
  const Fixture& f = fixture();
  StickerSpec s{.id = "s1", .image = "photo"};
  for (int k = 0; k < count; ++k) {
    Constraint c = f.scene.constraints[k];
    c.image /= 2;
    s.constraints.push_back({"c" + std::to_string(k + 1), c});
  }
  return {s};
}

std::unique_ptr<TexturingEngine> makeEngine() {
  auto s = TexturingEngine::create(fixture().scene.model, options(), fixture().loader());
  EXPECT_TRUE(s.hasValue()) << s.status().toString();
  return s ? std::move(s).value() : nullptr;
}

TEST(TexturingEngine, PaintsWhatTheEngineAlonePaints) {
  auto engine = makeEngine();
  ASSERT_TRUE(engine);
  const std::vector<StickerSpec> state = stickersWithConstraints(12);
  auto frame = engine->render(state);
  ASSERT_TRUE(frame.hasValue()) << frame.status().toString();
  ASSERT_EQ(frame->stickers.size(), 1u);
  EXPECT_TRUE(frame->stickers[0].painted) << frame->stickers[0].problem;
  EXPECT_EQ(frame->width, 256);
  EXPECT_GT(frame->painted_texels, 256 * 256 / 10);
  // The same with the engine's parts directly.
  const Fixture& f = fixture();
  std::vector<Constraint> cs;
  for (const ConstraintSpec& c : state[0].constraints) cs.push_back(c.constraint);
  auto mapping = computeMapping(f.scene.model, cs, state[0].mode);
  ASSERT_TRUE(mapping.hasValue());
  auto photo = readImageFromMemory(std::span<const uint8_t>(reinterpret_cast<const uint8_t*>(f.assets.at("photo").data()),
                                                            f.assets.at("photo").size()),
                                   "photo");
  ASSERT_TRUE(photo.hasValue());
  const MipPyramid pyramid = MipPyramid::build(std::move(photo).value());
  auto renderer = render::createCpuRenderer();
  const Atlas& atlas = engine->atlas();
  const AtlasLayout layout{atlas.width, atlas.height, &atlas.uvs, &atlas.face_uvs};
  const StickerLayerInput in{&pyramid, &*mapping, true, {}};
  auto direct = paintAtlas(*renderer, f.scene.model, layout, {&in, 1});
  ASSERT_TRUE(direct.hasValue());
  EXPECT_EQ(direct->atlas.rgba, frame->atlas.rgba);
  // Preview frames are half the size.
  auto preview = engine->render(state, true);
  ASSERT_TRUE(preview.hasValue());
  EXPECT_TRUE(preview->preview);
  EXPECT_EQ(preview->width, 128);
}

TEST(TexturingEngine, IncrementalEditsEqualAFreshSessionAndAvoidFullSolves) {
  auto engine = makeEngine();
  ASSERT_TRUE(engine);
  std::vector<StickerSpec> state = stickersWithConstraints(10);
  ASSERT_TRUE(engine->render(state).hasValue());
  EXPECT_EQ(engine->fullConstraintSolves(), 1);
  std::vector<ConstraintSpec>& cs = state[0].constraints;
  auto find = [&](const std::string& id) {
    return std::find_if(cs.begin(), cs.end(), [&](const ConstraintSpec& c) { return c.id == id; });
  };
  auto repaint = [&] {
    auto frame = engine->render(state, true);
    ASSERT_TRUE(frame.hasValue()) << frame.status().toString();
    EXPECT_TRUE(frame->stickers[0].painted) << frame->stickers[0].problem;
  };
  // A drag (image side), a mesh-side move, an addition and a deletion: none needs all columns.
  for (int step = 1; step <= 4; ++step) {
    find("c4")->constraint.image = Eigen::Vector2d(300.0 + 5 * step, 200.0);
    repaint();
  }
  find("c6")->constraint.mesh = SurfacePoint::atVertex(700);
  repaint();
  Constraint extra = fixture().scene.constraints[10];
  extra.image /= 2;
  cs.push_back({"c11", extra});
  repaint();
  cs.erase(find("c3"));
  repaint();
  EXPECT_EQ(engine->fullConstraintSolves(), 1);
  auto incremental = engine->render(state);
  ASSERT_TRUE(incremental.hasValue());
  auto fresh = makeEngine();
  ASSERT_TRUE(fresh);
  auto reference = fresh->render(state);
  ASSERT_TRUE(reference.hasValue());
  // Same state, same pixels (the solver's incremental updates agree with a fresh solve to 1e-9 px).
  int64_t differ = 0;
  for (size_t k = 0; k < reference->atlas.rgba.size(); ++k)
    differ += std::abs(int(reference->atlas.rgba[k]) - int(incremental->atlas.rgba[k])) > 1;
  EXPECT_EQ(differ, 0);
}

// prepareDrags readies the solvers after a full frame; the drag's previews are then the ones an
// unprepared engine paints, bit for bit.
TEST(TexturingEngine, PreparedDragsPaintTheSamePreviews) {
  auto prepared = makeEngine(), lazy = makeEngine();
  ASSERT_TRUE(prepared && lazy);
  std::vector<StickerSpec> state = stickersWithConstraints(10);
  ASSERT_TRUE(prepared->render(state).hasValue());
  ASSERT_TRUE(lazy->render(state).hasValue());
  prepared->prepareDrags();
  for (int step = 1; step <= 3; ++step) {
    state[0].constraints[4].constraint.image = Eigen::Vector2d(300.0 + 5 * step, 200.0);
    auto a = prepared->render(state, true), b = lazy->render(state, true);
    ASSERT_TRUE(a.hasValue() && b.hasValue());
    ASSERT_TRUE(a->stickers[0].painted) << a->stickers[0].problem;
    EXPECT_EQ(a->atlas.rgba, b->atlas.rgba) << "step " << step;
  }
}

TEST(TexturingEngine, ASickStickerIsReportedAndTheOthersStillPaint) {
  auto engine = makeEngine();
  ASSERT_TRUE(engine);
  std::vector<StickerSpec> state = stickersWithConstraints(12);
  state.push_back({.id = "s14", .image = "garbage"});
  state.push_back({.id = "s15", .image = "photo"});  // no constraints
  state.push_back({.id = "s16", .image = "missing"});
  auto frame = engine->render(state);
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
  state.resize(1);
  auto glb = engine->exportGlb(state);
  ASSERT_TRUE(glb.hasValue()) << glb.status().toString();
  auto back = readMeshFromMemory(std::string_view(reinterpret_cast<const char*>(glb->data()), glb->size()), "glb");
  ASSERT_TRUE(back.hasValue()) << back.status().toString();
  EXPECT_EQ(back->numFaces(), fixture().scene.model.numFaces());
  EXPECT_TRUE(back->hasUVs());
  EXPECT_NE(engine->mapping("s1"), nullptr);
  EXPECT_EQ(engine->mapping("s14"), nullptr);
}

// Topology once per mesh: the engine's welded view is the one its solvers and painters hold (no
// stage welds the mesh again), and every solver forked per sticker shares it too.
TEST(TexturingEngine, TheMeshIsWeldedOnceForEveryStage) {
  auto engine = makeEngine();
  ASSERT_TRUE(engine);
  // Holders: the engine, the base solver and the feathering solvers of the full and preview
  // painters (which took their smooth normals from it). A stage with a weld of its own would not
  // be among them.
  EXPECT_EQ(engine->topology().use_count(), 4);
  ASSERT_TRUE(engine->render(stickersWithConstraints(12)).hasValue());
  EXPECT_EQ(engine->topology().use_count(), 5);  // and the sticker's solver, forked from the base
  EXPECT_EQ(engine->topology()->welded.faces.rows(), fixture().scene.model.numFaces());
}

// The one-shot is one full render of an engine: the same pixels, the mappings of the painted
// stickers, none for the others.
TEST(TexturingEngine, PaintModelIsOneFullRenderOfAnEngine) {
  std::vector<StickerSpec> stickers = stickersWithConstraints(12);
  stickers.push_back({.id = "s2", .image = "photo"});  // too few constraints: not painted
  auto model = paintModel(fixture().scene.model, stickers, fixture().loader(), options());
  ASSERT_TRUE(model.hasValue()) << model.status().toString();
  auto engine = makeEngine();
  ASSERT_TRUE(engine);
  auto frame = engine->render(stickers);
  ASSERT_TRUE(frame.hasValue());
  EXPECT_FALSE(model->frame.preview);
  EXPECT_EQ(model->frame.atlas.rgba, frame->atlas.rgba);
  EXPECT_EQ(model->frame.painted_texels, frame->painted_texels);
  ASSERT_EQ(model->frame.stickers.size(), 2u);
  EXPECT_TRUE(model->frame.stickers[0].painted);
  EXPECT_FALSE(model->frame.stickers[1].painted);
  ASSERT_EQ(model->mappings.size(), 2u);
  EXPECT_EQ(model->mappings[0].image.rows(), fixture().scene.model.numVertices());
  EXPECT_EQ(model->mappings[1].image.rows(), 0);
  EXPECT_EQ(model->mesh.numFaces(), fixture().scene.model.numFaces());
  EXPECT_EQ(model->atlas.face_uvs.rows(), fixture().scene.model.numFaces());
  EXPECT_EQ(model->renderer, "cpu");
}

// The mesh's own texture is the base of an atlas that keeps the mesh's UVs, and only of such an
// atlas: with generated charts it would land on the wrong texels.
TEST(TexturingEngine, TheMeshTextureIsTheBaseOnlyOfTheMeshsOwnLayout) {
  LinearImage red;
  red.width = 64;
  red.height = 64;
  red.rgba.assign(size_t{64} * 64 * 4, 0);
  for (size_t k = 0; k < red.rgba.size(); k += 4) red.rgba[k] = red.rgba[k + 3] = 65535;
  const std::vector<StickerSpec> none;
  auto countRed = [](const Image8& a) {
    int64_t n = 0;
    for (size_t k = 0; k < a.rgba.size(); k += 4) n += a.rgba[k] == 255 && a.rgba[k + 1] == 0 && a.rgba[k + 2] == 0;
    return n;
  };
  auto own = paintModel(fixture().scene.model, none, fixture().loader(), options(), red);
  ASSERT_TRUE(own.hasValue()) << own.status().toString();
  EXPECT_FALSE(own->atlas.stats.generated);
  EXPECT_GT(countRed(own->frame.atlas), int64_t{256} * 256 / 4);
  TexturingOptions charts = options();
  charts.keep_mesh_uvs = false;
  auto generated = paintModel(fixture().scene.model, none, fixture().loader(), charts, red);
  ASSERT_TRUE(generated.hasValue()) << generated.status().toString();
  EXPECT_TRUE(generated->atlas.stats.generated);
  EXPECT_EQ(countRed(generated->frame.atlas), 0);
}

}  // namespace
}  // namespace flexi
