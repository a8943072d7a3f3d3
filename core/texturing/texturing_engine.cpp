#include "core/texturing/texturing_engine.h"

#include <algorithm>
#include <chrono>

#include "core/image/image_convert.h"

namespace flexi {
namespace {

bool samePoint(const SurfacePoint& a, const SurfacePoint& b) {
  if (a.isVertex() || b.isVertex()) return a.vertex == b.vertex;
  return a.face == b.face && a.bary == b.bary;
}

Expected<LinearImage> decodeAsset(const AssetLoader& assets, const std::string& id, const std::string& what,
                                  int64_t max_pixels) {
  auto bytes = assets(id);
  if (!bytes) return invalidArgument(what + " " + id + ": " + bytes.status().message());
  ImageReadOptions ro;
  ro.max_pixels = max_pixels;
  const auto* data = reinterpret_cast<const uint8_t*>(bytes->data());
  auto image = readImageFromMemory(std::span<const uint8_t>(data, bytes->size()), what + " " + id, ro);
  if (!image) return invalidArgument(what + " " + id + ": " + image.status().message());
  return image;
}

// a without its element skip_a (skip_a >= a.size(): none) has b's ids in b's order
bool sameIds(const std::vector<ConstraintSpec>& a, const std::vector<ConstraintSpec>& b, size_t skip_a) {
  if (a.size() - (skip_a < a.size() ? 1 : 0) != b.size()) return false;
  for (size_t i = 0, j = 0; i < a.size(); ++i) {
    if (i == skip_a) continue;
    if (a[i].id != b[j++].id) return false;
  }
  return true;
}

}  // namespace

Expected<EncodedImage> encodeTexture(const Image8& atlas, const TextureExportOptions& options) {
  ImageWriteOptions wo;
  wo.format = options.format;
  wo.jpeg_quality = options.jpeg_quality;
  FLEXI_ASSIGN_OR_RETURN(std::vector<uint8_t> bytes, encodeImage(atlas, wo));
  return EncodedImage{std::move(bytes), options.format == ImageFileFormat::kPng ? "image/png" : "image/jpeg"};
}

Expected<std::vector<uint8_t>> texturedGlb(const Mesh& mesh, const Atlas& atlas, const Image8& image,
                                           const TextureExportOptions& options) {
  FLEXI_ASSIGN_OR_RETURN(EncodedImage texture, encodeTexture(image, options));
  GlbOptions go;
  go.draco = options.draco;
  return writeTexturedGlb(mesh, atlas.uvs, atlas.face_uvs, texture, go);
}

Expected<std::unique_ptr<TexturingEngine>> TexturingEngine::create(Mesh mesh, const TexturingOptions& options,
                                                                   AssetLoader assets,
                                                                   std::optional<LinearImage> base_texture,
                                                                   SetupProgress progress) {
  FLEXI_RETURN_IF_ERROR(validateMesh(mesh));
  std::unique_ptr<TexturingEngine> s(new TexturingEngine());
  s->options_ = options;
  s->assets_ = std::move(assets);
  auto report = [&](const char* stage, double f) {
    if (progress) progress(stage, f);
  };
  // Shares of the setup, roughly as they weigh on a large generated atlas.
  AtlasOptions ao;
  ao.size = options.atlas_size;
  ao.use_mesh_uvs = options.keep_mesh_uvs;
  if (progress) ao.progress = [&](float f) {
    report("atlas", 0.6 * f);
    return true;
  };
  report("atlas", 0.0);
  // The mesh's topology once, for the atlas, the solvers and both painters.
  s->topology_ = computeTopology(mesh);
  FLEXI_ASSIGN_OR_RETURN(s->atlas_, makeAtlas(mesh, ao, s->topology_->welded));
  report("geodesics", 0.6);
  FLEXI_ASSIGN_OR_RETURN(MappingSolver solver, MappingSolver::create(mesh, options.mapping, s->topology_));
  report("painter", 0.85);
  s->base_solver_.emplace(std::move(solver));
  FLEXI_ASSIGN_OR_RETURN(s->renderer_, options.make_renderer ? options.make_renderer(options.renderer)
                                                              : render::createRenderer(options.renderer));
  // The mesh's own texture lies in the mesh's UV layout: it can be painted under only an atlas
  // that keeps that layout.
  std::optional<LinearImage> base, half_base;
  if (base_texture && !s->atlas_.stats.generated) {
    base = resizeLinear(*base_texture, s->atlas_.width, s->atlas_.height);
    if (options.preview_half)
      half_base = resizeLinear(*base_texture, std::max(1, s->atlas_.width / 2), std::max(1, s->atlas_.height / 2));
  }
  const AtlasLayout full{s->atlas_.width, s->atlas_.height, &s->atlas_.uvs, &s->atlas_.face_uvs};
  FLEXI_ASSIGN_OR_RETURN(AtlasPainter painter, AtlasPainter::create(mesh, full, std::move(base), options.paint, s->topology_));
  s->full_.emplace(std::move(painter));
  if (options.preview_half) {
    const AtlasLayout half{std::max(1, s->atlas_.width / 2), std::max(1, s->atlas_.height / 2), &s->atlas_.uvs,
                           &s->atlas_.face_uvs};
    PaintOptions preview = options.paint;
    if (options.preview_dbuffer_max_side > 0)
      preview.dbuffer_max_side = preview.dbuffer_max_side > 0
                                     ? std::min(preview.dbuffer_max_side, options.preview_dbuffer_max_side)
                                     : options.preview_dbuffer_max_side;
    FLEXI_ASSIGN_OR_RETURN(AtlasPainter small, AtlasPainter::create(mesh, half, std::move(half_base), preview, s->topology_));
    s->half_.emplace(std::move(small));
  }
  s->mesh_ = std::move(mesh);
  report("painter", 1.0);
  return s;
}

void TexturingEngine::syncSticker(const StickerSpec& spec, Engine& e, std::string& problem) {
  // The photo (and its mask): only when they changed.
  if (spec.image != e.image || spec.mask != e.mask || (!e.photo && e.photo_problem.empty())) {
    e.image = spec.image;
    e.mask = spec.mask;
    e.photo.reset();
    e.photo_problem.clear();
    auto photo = decodeAsset(assets_, spec.image, "photo", options_.max_image_pixels);
    if (photo && !spec.mask.empty()) {
      auto mask = decodeAsset(assets_, spec.mask, "mask", options_.max_image_pixels);
      if (!mask) {
        photo = mask.status();
      } else if (Status st = applyMask(*photo, *mask); !st) {
        photo = invalidArgument("mask " + spec.mask + ": " + st.message());
      }
    }
    if (photo) {
      e.photo.emplace(MipPyramid::build(std::move(photo).value()));
    } else {
      e.photo_problem = photo.status().message();
    }
  }
  if (!e.photo_problem.empty()) {
    problem = e.photo_problem;
    return;
  }
  // The constraints: the smallest solver edit that turns what it holds into what the spec says.
  if (!e.solver) e.solver.emplace(base_solver_->fork());
  const std::vector<ConstraintSpec>& want = spec.constraints;
  std::vector<ConstraintSpec>& have = e.constraints;
  Status st;
  if (sameIds(have, want, have.size())) {
    for (size_t k = 0; k < want.size() && st; ++k) {
      if (!samePoint(have[k].constraint.mesh, want[k].constraint.mesh)) {
        st = e.solver->moveMeshPoint(static_cast<int>(k), want[k].constraint.mesh);
        if (st) st = e.solver->moveImagePoint(static_cast<int>(k), want[k].constraint.image);
      } else if (have[k].constraint.image != want[k].constraint.image) {
        st = e.solver->moveImagePoint(static_cast<int>(k), want[k].constraint.image);
      }
    }
  } else if (want.size() == have.size() + 1 && sameIds(want, have, want.size() - 1)) {
    st = e.solver->addConstraint(want.back().constraint);
  } else if (have.size() == want.size() + 1 && [&] {
               for (size_t r = 0; r < have.size(); ++r)
                 if (sameIds(have, want, r)) {
                   st = e.solver->removeConstraint(static_cast<int>(r));
                   return true;
                 }
               return false;
             }()) {
  } else {
    std::vector<Constraint> all;
    for (const ConstraintSpec& c : want) all.push_back(c.constraint);
    st = e.solver->setConstraints(all);
    ++full_solves_;
  }
  if (!st) {
    // The solver may be half updated: rebuild it from scratch next time.
    e.solver.reset();
    have.clear();
    problem = st.message();
    return;
  }
  have = want;
  const int need = minimumConstraints(spec.mode);
  if (static_cast<int>(want.size()) < need) {
    problem = std::string(toString(spec.mode)) + " needs at least " + std::to_string(need) +
              " constraints, the sticker has " + std::to_string(want.size());
    return;
  }
  auto mapping = e.solver->solve(spec.mode);
  if (!mapping) {
    problem = mapping.status().message();
    return;
  }
  e.mapping = *mapping;
}

Expected<AtlasFrame> TexturingEngine::render(std::span<const StickerSpec> stickers, bool preview) {
  const auto t0 = std::chrono::steady_clock::now();
  // Stickers that are gone take their engines with them.
  for (auto it = engines_.begin(); it != engines_.end();) {
    const bool present =
        std::any_of(stickers.begin(), stickers.end(), [&](const StickerSpec& s) { return s.id == it->first; });
    it = present ? std::next(it) : engines_.erase(it);
  }
  AtlasFrame frame;
  std::vector<StickerLayerInput> inputs;
  for (const StickerSpec& spec : stickers) {
    Engine& e = engines_[spec.id];
    e.mapping = nullptr;
    StickerStatus status{spec.id};
    syncSticker(spec, e, status.problem);
    if (e.mapping) {
      status.mode_used = toString(e.mapping->stats.mode_used);
      const std::vector<double>& r = e.mapping->stats.constraint_residuals;
      for (size_t i = 0; i < spec.constraints.size() && i < r.size(); ++i)
        status.residuals.emplace_back(spec.constraints[i].id, r[i]);
    }
    if (status.problem.empty() && e.mapping && e.photo) {
      inputs.push_back(StickerLayerInput{&*e.photo, e.mapping, spec.use_dbuffer, spec.local});
      status.painted = true;
    }
    frame.stickers.push_back(std::move(status));
  }
  AtlasPainter& painter = preview && half_ ? *half_ : *full_;
  FLEXI_ASSIGN_OR_RETURN(render::PaintResult painted, painter.paint(*renderer_, inputs));
  frame.width = painted.atlas.width;
  frame.height = painted.atlas.height;
  frame.painted_texels = painted.painted_texels;
  frame.preview = preview && half_;
  half_painted_ = half_painted_ || (frame.preview && !inputs.empty());  // a sticker's buffers exist
  frame.atlas = std::move(painted.atlas);
  if (!frame.preview) {
    last_full_ = frame.atlas;
    last_full_specs_.assign(stickers.begin(), stickers.end());
  }
  frame.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return frame;
}

void TexturingEngine::prepareDrags() {
  if (half_ && !half_painted_ && last_full_) {
    const std::vector<StickerSpec> specs = last_full_specs_;
    (void)render(specs, true);  // the same state: no solver changes, only the painter's buffers
  }
  for (auto& [id, e] : engines_)
    if (e.solver && e.mapping) e.solver->prepareImageMoves();
}

Expected<Image8> TexturingEngine::fullAtlas(std::span<const StickerSpec> stickers) {
  if (!last_full_ || !std::equal(stickers.begin(), stickers.end(), last_full_specs_.begin(), last_full_specs_.end()))
    FLEXI_RETURN_IF_ERROR(render(stickers, false).status());
  return *last_full_;
}

Expected<std::vector<uint8_t>> TexturingEngine::exportGlb(std::span<const StickerSpec> stickers,
                                                          const TextureExportOptions& options) {
  FLEXI_ASSIGN_OR_RETURN(Image8 image, fullAtlas(stickers));
  return texturedGlb(mesh_, atlas_, image, options);
}

const Mapping* TexturingEngine::mapping(const std::string& sticker_id) const {
  auto it = engines_.find(sticker_id);
  return it == engines_.end() ? nullptr : it->second.mapping;
}

Expected<PaintedModel> paintModel(Mesh mesh, std::span<const StickerSpec> stickers, AssetLoader assets,
                                  const TexturingOptions& options, std::optional<LinearImage> base_texture) {
  TexturingOptions one_shot = options;
  one_shot.preview_half = false;  // one full frame: no preview painter to set up
  FLEXI_ASSIGN_OR_RETURN(std::unique_ptr<TexturingEngine> engine,
                         TexturingEngine::create(std::move(mesh), one_shot, std::move(assets), std::move(base_texture)));
  PaintedModel out;
  FLEXI_ASSIGN_OR_RETURN(out.frame, engine->render(stickers, false));
  for (const StickerSpec& s : stickers) {
    const Mapping* m = engine->mapping(s.id);
    out.mappings.push_back(m ? *m : Mapping{});
  }
  out.renderer = engine->rendererName();
  out.mesh = std::move(engine->mesh_);
  out.atlas = std::move(engine->atlas_);
  return out;
}

}  // namespace flexi
