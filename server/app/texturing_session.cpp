#include "server/app/texturing_session.h"

#include <atomic>
#include <chrono>
#include <filesystem>
#include <span>

#include <fstream>
#include <sstream>
#include <unistd.h>

#include "core/export/glb_writer.h"
#include "core/export/textured_obj_writer.h"
#include "server/app/zip_writer.h"
#include "core/image/image_convert.h"
#include "core/image/image_io.h"

namespace flexi::server {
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
  auto image = readImageFromMemory(std::span<const uint8_t>(data, bytes->size()), what, ro);
  if (!image) return invalidArgument(what + ": " + image.status().message());
  return image;
}

}  // namespace

Expected<std::unique_ptr<TexturingSession>> TexturingSession::create(Mesh mesh, const TexturingOptions& options,
                                                                     AssetLoader assets, SetupProgress progress) {
  FLEXI_RETURN_IF_ERROR(validateMesh(mesh));
  std::unique_ptr<TexturingSession> s(new TexturingSession());
  s->options_ = options;
  s->assets_ = std::move(assets);
  auto report = [&](const char* stage, double f) {
    if (progress) progress(stage, f);
  };
  // Shares of the setup, roughly as they weigh on a large generated atlas.
  AtlasOptions ao;
  ao.size = options.atlas_size;
  if (progress) ao.progress = [&](float f) {
    report("atlas", 0.6 * f);
    return true;
  };
  report("atlas", 0.0);
  FLEXI_ASSIGN_OR_RETURN(s->atlas_, makeAtlas(mesh, ao));
  report("geodesics", 0.6);
  FLEXI_ASSIGN_OR_RETURN(MappingSolver solver, MappingSolver::create(mesh, options.mapping));
  report("painter", 0.85);
  s->base_solver_.emplace(std::move(solver));
  FLEXI_ASSIGN_OR_RETURN(s->renderer_, options.make_renderer ? options.make_renderer(options.renderer)
                                                              : render::createRenderer(options.renderer));
  const AtlasLayout full{s->atlas_.width, s->atlas_.height, &s->atlas_.uvs, &s->atlas_.face_uvs};
  FLEXI_ASSIGN_OR_RETURN(AtlasPainter painter, AtlasPainter::create(mesh, full, std::nullopt, options.paint));
  s->full_.emplace(std::move(painter));
  if (options.preview_half) {
    const AtlasLayout half{std::max(1, s->atlas_.width / 2), std::max(1, s->atlas_.height / 2), &s->atlas_.uvs,
                           &s->atlas_.face_uvs};
    PaintOptions preview = options.paint;
    if (options.preview_dbuffer_max_side > 0)
      preview.dbuffer_max_side = preview.dbuffer_max_side > 0
                                     ? std::min(preview.dbuffer_max_side, options.preview_dbuffer_max_side)
                                     : options.preview_dbuffer_max_side;
    FLEXI_ASSIGN_OR_RETURN(AtlasPainter small, AtlasPainter::create(mesh, half, std::nullopt, preview));
    s->half_.emplace(std::move(small));
  }
  s->mesh_ = std::move(mesh);
  report("painter", 1.0);
  return s;
}

Status TexturingSession::syncSticker(const StickerSpec& spec, Engine& e, std::string& problem) {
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
        photo = st;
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
    return Status::ok();
  }
  // The constraints: the smallest solver edit that turns what it holds into what the spec says.
  if (!e.solver) e.solver.emplace(base_solver_->fork());
  const std::vector<ConstraintSpec>& want = spec.constraints;
  std::vector<ConstraintSpec>& have = e.constraints;
  Status st;
  auto sameIds = [](const std::vector<ConstraintSpec>& a, const std::vector<ConstraintSpec>& b, size_t skip_a) {
    // a without its element skip_a (skip_a >= a.size(): none) has b's ids in b's order
    if (a.size() - (skip_a < a.size() ? 1 : 0) != b.size()) return false;
    for (size_t i = 0, j = 0; i < a.size(); ++i) {
      if (i == skip_a) continue;
      if (a[i].id != b[j++].id) return false;
    }
    return true;
  };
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
    return Status::ok();
  }
  have = want;
  e.mode = spec.mode;
  const int need = minimumConstraints(spec.mode);
  if (static_cast<int>(want.size()) < need) {
    problem = std::string(toString(spec.mode)) + " needs at least " + std::to_string(need) + " constraints, the sticker has " +
              std::to_string(want.size());
    return Status::ok();
  }
  auto mapping = e.solver->solve(spec.mode);
  if (!mapping) {
    problem = mapping.status().message();
    return Status::ok();
  }
  e.mapping = *mapping;
  return Status::ok();
}

Expected<AtlasFrame> TexturingSession::render(const SessionState& state, bool preview) {
  const auto t0 = std::chrono::steady_clock::now();
  // Stickers that are gone take their engines with them.
  for (auto it = engines_.begin(); it != engines_.end();) {
    bool present = false;
    for (const StickerSpec& s : state.stickers) present = present || s.id == it->first;
    it = present ? std::next(it) : engines_.erase(it);
  }
  AtlasFrame frame;
  std::vector<StickerLayerInput> inputs;
  for (const StickerSpec& spec : state.stickers) {
    Engine& e = engines_[spec.id];
    e.mapping = nullptr;
    StickerStatus status{spec.id, false, {}};
    FLEXI_RETURN_IF_ERROR(syncSticker(spec, e, status.problem));
    if (e.mapping) {
      status.mode_used = toString(e.mapping->stats.mode_used);
      const std::vector<double>& r = e.mapping->stats.constraint_residuals;
      for (size_t i = 0; i < spec.constraints.size() && i < r.size(); ++i)
        status.residuals.emplace_back(spec.constraints[i].id, r[i]);
    }
    if (status.problem.empty() && e.mapping && e.photo) {
      StickerLayerInput in{&*e.photo, e.mapping, spec.use_dbuffer, spec.local};
      inputs.push_back(in);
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
  frame.atlas = std::move(painted.atlas);
  if (!frame.preview) {
    last_full_ = frame.atlas;
    last_full_state_ = toJson(state);
  }
  frame.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return frame;
}

Expected<std::vector<uint8_t>> TexturingSession::exportGlb(const SessionState& state, bool draco) {
  if (!last_full_ || last_full_state_ != toJson(state)) FLEXI_RETURN_IF_ERROR(render(state, false).status());
  FLEXI_ASSIGN_OR_RETURN(std::vector<uint8_t> png, encodeImage(*last_full_));
  EncodedImage texture{std::move(png), "image/png"};
  GlbOptions go;
  go.draco = draco;
  return writeTexturedGlb(mesh_, atlas_.uvs, atlas_.face_uvs, texture, go);
}

Expected<std::string> TexturingSession::exportObjZip(const SessionState& state) {
  if (!last_full_ || last_full_state_ != toJson(state)) FLEXI_RETURN_IF_ERROR(render(state, false).status());
  FLEXI_ASSIGN_OR_RETURN(std::vector<uint8_t> png, encodeImage(*last_full_));
  // The OBJ writer writes files: into a private temporary directory, read back, removed.
  static std::atomic<uint64_t> counter{0};
  const std::filesystem::path dir = std::filesystem::temp_directory_path() /
                                    ("flexistickers_obj_" + std::to_string(::getpid()) + "_" + std::to_string(counter++));
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) return ioError("OBJ export: cannot create a temporary directory: " + ec.message());
  Status st = writeTexturedObj((dir / "model.obj").string(), mesh_, atlas_.uvs, atlas_.face_uvs,
                               EncodedImage{std::move(png), "image/png"});
  std::string files[3];
  const char* names[3] = {"model.obj", "model.mtl", "model.png"};
  for (int k = 0; k < 3 && st; ++k) {
    std::ifstream in(dir / names[k], std::ios::binary);
    std::ostringstream text;
    text << in.rdbuf();
    files[k] = text.str();
    if (!in) st = ioError(std::string("OBJ export: cannot read back ") + names[k]);
  }
  std::filesystem::remove_all(dir, ec);
  FLEXI_RETURN_IF_ERROR(st);
  const ZipEntry entries[3] = {{names[0], files[0]}, {names[1], files[1]}, {names[2], files[2]}};
  return writeZip(entries);
}

const Mapping* TexturingSession::mapping(const std::string& sticker_id) const {
  auto it = engines_.find(sticker_id);
  return it == engines_.end() ? nullptr : it->second.mapping;
}

}  // namespace flexi::server
