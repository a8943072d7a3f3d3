// Where a server frame's time goes (issue 16: one preview frame of the demo's mug case ≤ 15 ms of
// CPU). The case is the server's demo session, built the way the server builds it: the mug of
// core/synthetic/mug_scene.h (25,856 faces, its own UVs as the 1024² atlas), its 1280×960
// synthetic photo and silhouette mask as PNG assets, 8 constraints, mode auto, D-Buffer and local
// culling on (the defaults of add_sticker).
//
//   BM_SessionPreview  a drag step: one constraint's image point moves 1 px, TexturingEngine
//                      paints the half-size preview, the frame is encoded as the server sends it
//                      (JPEG, quality 85)
//   BM_SessionFull     the settle frame: the same at full size, PNG at zlib level 1 (png_fast)
//   BM_Phase*          the preview's steps one by one, through the same public calls the session
//                      makes (mapping sync, facing streams + layer geometry, D-Buffer pass, atlas
//                      pass with composite, gutter dilation, encode)
//
// Wall time (UseRealTime) on all hardware threads, as the server paints, and the CPU time of the
// whole process (MeasureProcessCPUTime: every TBB thread counted), which is what the issue's
// 15 ms target and a shared machine's other load do not blur. Run:
// build/bench/session_frame_bench [--benchmark_filter=Session]

#include <benchmark/benchmark.h>

#include <cstdlib>
#include <map>
#include <memory>

#include "core/image/image_convert.h"
#include "core/image/image_io.h"
#include "core/mesh/smooth_normals.h"
#include "core/paint/gutter_dilation.h"
#include "core/paint/layer_geometry.h"
#include "core/render/renderer.h"
#include "core/synthetic/mug_scene.h"
#include "core/synthetic/photo_render.h"
#include "core/synthetic/procedural_texture.h"
#include "core/visibility/local_culling.h"
#include "server/app/demo_session.h"
#include "core/texturing/texturing_engine.h"

namespace {

using namespace flexi;
using namespace flexi::server;

struct Case {
  PhotoScene scene;
  std::map<std::string, std::string> assets;  // "photo", "mask": PNG bytes
  std::vector<StickerSpec> state;  // the stickers
};

[[noreturn]] void fail(const Status& st) {
  std::fprintf(stderr, "session_frame_bench: %s\n", st.toString().c_str());
  std::abort();
}

const Case& mugCase() {
  static std::unique_ptr<Case> c;
  if (c) return *c;
  c = std::make_unique<Case>();
  const MugSceneOptions options;
  c->scene = makeMugScene(options);
  const MipPyramid texture = MipPyramid::build(makeMugTexture(mugTextureOptions(options)));
  auto photo = SyntheticPhoto::render(c->scene.object, c->scene.model.uvs, c->scene.model.face_uvs, texture,
                                      c->scene.camera, mugPhotoRenderOptions(c->scene));
  if (!photo) fail(photo.status());
  auto png = encodeImage(toImage8(photo->image()));
  auto mask = encodeImage(demoSilhouetteMask(*photo));
  if (!png) fail(png.status());
  if (!mask) fail(mask.status());
  c->assets["photo"].assign(reinterpret_cast<const char*>(png->data()), png->size());
  c->assets["mask"].assign(reinterpret_cast<const char*>(mask->data()), mask->size());
  StickerSpec sticker;
  sticker.id = "s1";
  sticker.image = "photo";
  sticker.mask = "mask";
  for (size_t k = 0; k < c->scene.constraints.size(); ++k)
    sticker.constraints.push_back({"c" + std::to_string(k + 2), c->scene.constraints[k]});
  c->state.push_back(sticker);
  return *c;
}

std::unique_ptr<TexturingEngine> makeSession(int preview_dbuffer_max_side = TexturingOptions{}.preview_dbuffer_max_side) {
  const Case& c = mugCase();
  TexturingOptions o;  // the server's defaults: 1024², previews at half size
  o.preview_dbuffer_max_side = preview_dbuffer_max_side;
  o.renderer.kind = render::RendererKind::kCpu;
  AssetLoader loader = [&c](const std::string& id) -> Expected<std::string> {
    auto it = c.assets.find(id);
    if (it == c.assets.end()) return notFound("asset " + id);
    return it->second;
  };
  auto s = TexturingEngine::create(c.scene.model, o, loader);
  if (!s) fail(s.status());
  return std::move(s).value();
}

// The drag: constraint 0's image point goes back and forth by 1 px, so every step is a real
// change of the mapping.
void step(std::vector<StickerSpec>& state, int64_t k) {
  Eigen::Vector2d& q = state[0].constraints[0].constraint.image;
  q.x() += (k & 1) ? -1.0 : 1.0;
}

// Arg: preview: the preview's D-Buffer side cap (TexturingOptions::preview_dbuffer_max_side: 640
// now, 1024 before); full: png_fast (1, ManagerOptions::frame_png_fast now) or not (0, before).
void sessionFrame(benchmark::State& bs, bool preview) {
  std::unique_ptr<TexturingEngine> session = makeSession(preview ? static_cast<int>(bs.range(0)) : 640);
  std::vector<StickerSpec> state = mugCase().state;
  ImageWriteOptions wo;
  wo.format = preview ? ImageFileFormat::kJpeg : ImageFileFormat::kPng;
  wo.jpeg_quality = 85;   // ManagerOptions::preview_jpeg_quality
  wo.png_compression = 1;  // ManagerOptions::frame_png_compression
  wo.png_fast = !preview && bs.range(0) == 1;  // ManagerOptions::frame_png_fast
  for (int warm = 0; warm < 2; ++warm) {
    step(state, warm);
    auto f = session->render(state, preview);
    if (!f) fail(f.status());
    if (!f->stickers[0].painted) fail(invalidArgument("the sticker is not painted: " + f->stickers[0].problem));
  }
  int64_t k = 0, bytes = 0, painted = 0;
  for (auto _ : bs) {
    step(state, k++);
    auto f = session->render(state, preview);
    if (!f) fail(f.status());
    auto encoded = encodeImage(f->atlas, wo);
    if (!encoded) fail(encoded.status());
    bytes = static_cast<int64_t>(encoded->size());
    painted = f->painted_texels;
  }
  bs.counters["painted_texels"] = static_cast<double>(painted);
  bs.counters["encoded_bytes"] = static_cast<double>(bytes);
  bs.counters["faces"] = mugCase().scene.model.numFaces();
}

void BM_SessionPreview(benchmark::State& bs) { sessionFrame(bs, true); }
void BM_SessionFull(benchmark::State& bs) { sessionFrame(bs, false); }
BENCHMARK(BM_SessionPreview)->Arg(640)->Arg(1024)->Unit(benchmark::kMillisecond)->MeasureProcessCPUTime()->UseRealTime();
BENCHMARK(BM_SessionFull)->Arg(1)->Arg(0)->Unit(benchmark::kMillisecond)->MeasureProcessCPUTime()->UseRealTime();

// ---- the preview's steps, each on its own ----------------------------------------------------

struct Phases {
  const Case& c = mugCase();
  std::optional<MappingSolver> solver;
  LinearImage photo_linear;
  std::optional<MipPyramid> photo;
  std::unique_ptr<render::Renderer> renderer;
  int atlas_w = 512, atlas_h = 512;  // the preview's
  std::vector<float> normals;
  std::vector<render::Layer> layers{1};
  std::vector<int32_t> kept;
  std::vector<float> toward;
  std::vector<int32_t> dilation;
  const Mapping* mapping = nullptr;

  Phases() {
    auto s = MappingSolver::create(c.scene.model, {});
    if (!s) fail(s.status());
    solver.emplace(std::move(s).value());
    std::vector<Constraint> all;
    for (const ConstraintSpec& cs : c.state[0].constraints) all.push_back(cs.constraint);
    if (Status st = solver->setConstraints(all); !st) fail(st);
    auto bytes = [&](const std::string& id) {
      return std::span<const uint8_t>(reinterpret_cast<const uint8_t*>(c.assets.at(id).data()), c.assets.at(id).size());
    };
    auto im = readImageFromMemory(bytes("photo"), "photo", {});
    auto mask = readImageFromMemory(bytes("mask"), "mask", {});
    if (!im) fail(im.status());
    if (!mask) fail(mask.status());
    if (Status st = applyMask(*im, *mask); !st) fail(st);
    photo.emplace(MipPyramid::build(std::move(im).value()));
    render::RendererOptions ro;
    ro.kind = render::RendererKind::kCpu;
    auto r = render::createRenderer(ro);
    if (!r) fail(r.status());
    renderer = std::move(r).value();
    const Normals n = smoothVertexNormals(c.scene.model);
    normals.resize(3 * static_cast<size_t>(n.rows()));
    for (Eigen::Index v = 0; v < n.rows(); ++v)
      for (int k = 0; k < 3; ++k) normals[3 * v + k] = static_cast<float>(n(v, k));
    const AtlasLayout layout{atlas_w, atlas_h, &c.scene.model.uvs, &c.scene.model.face_uvs};
    dilation = dilationMap(atlasCoverage(layout), atlas_w, atlas_h);
    sync(0);
    geometry();
    if (Status st = renderer->buildDBuffers(layers); !st) fail(st);
  }
  void sync(int64_t k) {
    Eigen::Vector2d q = solver->constraints()[0].image;
    q.x() += (k & 1) ? -1.0 : 1.0;
    if (Status st = solver->moveImagePoint(0, q); !st) fail(st);
    auto m = solver->solve(kDefaultMappingMode);
    if (!m) fail(m.status());
    mapping = *m;
  }
  void geometry() {
    render::Layer& layer = layers[0];
    layer.image = &*photo;
    layer.local_cull = true;
    dbufferSize(photo->width(), photo->height(), TexturingOptions{}.preview_dbuffer_max_side, layer.dbuffer_width,
                layer.dbuffer_height);
    auto t = towardLocalCameras(*mapping);
    if (!t) fail(t.status());
    toward = std::move(t).value();
    const FacingStreams facing{normals, toward};
    const AtlasLayout layout{atlas_w, atlas_h, &c.scene.model.uvs, &c.scene.model.face_uvs};
    if (Status st = buildLayerGeometry(c.scene.model.faces, layout, *mapping, photo->width(), photo->height(),
                                       layer.dbuffer_width, layer.dbuffer_height, layer.geometry, kept, &facing);
        !st)
      fail(st);
  }
  render::AtlasTarget target(bool dilate) const {
    render::AtlasTarget t;
    t.width = atlas_w;
    t.height = atlas_h;
    t.base_color = PaintOptions{}.base_color;
    t.dilation = dilate ? &dilation : nullptr;
    return t;
  }
};

Phases& phases() {
  static Phases p;
  return p;
}

void BM_PhaseMappingSync(benchmark::State& bs) {
  Phases& p = phases();
  int64_t k = 0;
  for (auto _ : bs) p.sync(k++);
  bs.SetLabel(toString(p.mapping->stats.mode_used));
}
void BM_PhaseLayerGeometry(benchmark::State& bs) {
  Phases& p = phases();
  for (auto _ : bs) p.geometry();
}
void BM_PhaseDBuffer(benchmark::State& bs) {
  Phases& p = phases();
  for (auto _ : bs)
    if (Status st = p.renderer->buildDBuffers(p.layers); !st) fail(st);
}
void BM_PhaseAtlasPass(benchmark::State& bs) {  // painting + composite, no dilation
  Phases& p = phases();
  for (auto _ : bs) benchmark::DoNotOptimize(p.renderer->paint(p.target(false), p.layers));
}
void BM_PhaseAtlasPassDilated(benchmark::State& bs) {  // the same with the gutter dilation
  Phases& p = phases();
  for (auto _ : bs) benchmark::DoNotOptimize(p.renderer->paint(p.target(true), p.layers));
}
// arg 0: preview JPEG 512², 1: full PNG 1024² (zlib level 1), 2: the same with png_fast (the server's)
void BM_PhaseEncode(benchmark::State& bs) {
  Phases& p = phases();
  const bool full = bs.range(0) >= 1;
  Image8 atlas;
  if (full) {
    std::unique_ptr<TexturingEngine> s = makeSession();
    auto f = s->render(mugCase().state, false);
    if (!f) fail(f.status());
    atlas = std::move(f->atlas);
  } else {
    auto r = p.renderer->paint(p.target(true), p.layers);
    if (!r) fail(r.status());
    atlas = std::move(r->atlas);
  }
  ImageWriteOptions wo;
  wo.format = full ? ImageFileFormat::kPng : ImageFileFormat::kJpeg;
  wo.jpeg_quality = 85;
  wo.png_compression = 1;
  wo.png_fast = bs.range(0) == 2;
  int64_t bytes = 0;
  for (auto _ : bs) {
    auto e = encodeImage(atlas, wo);
    if (!e) fail(e.status());
    bytes = static_cast<int64_t>(e->size());
  }
  bs.counters["bytes"] = static_cast<double>(bytes);
}

BENCHMARK(BM_PhaseMappingSync)->Unit(benchmark::kMillisecond)->MeasureProcessCPUTime()->UseRealTime();
BENCHMARK(BM_PhaseLayerGeometry)->Unit(benchmark::kMillisecond)->MeasureProcessCPUTime()->UseRealTime();
BENCHMARK(BM_PhaseDBuffer)->Unit(benchmark::kMillisecond)->MeasureProcessCPUTime()->UseRealTime();
BENCHMARK(BM_PhaseAtlasPass)->Unit(benchmark::kMillisecond)->MeasureProcessCPUTime()->UseRealTime();
BENCHMARK(BM_PhaseAtlasPassDilated)->Unit(benchmark::kMillisecond)->MeasureProcessCPUTime()->UseRealTime();
BENCHMARK(BM_PhaseEncode)->Arg(0)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->MeasureProcessCPUTime()->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
