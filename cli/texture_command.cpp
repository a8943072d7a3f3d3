#include "cli/texture_command.h"

#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <optional>
#include <sstream>
#include <utility>

#include "core/export/textured_obj_writer.h"
#include "core/image/image_io.h"
#include "core/io/mesh_reader.h"
#include "core/render/renderer.h"
#include "core/texturing/texturing_engine.h"
#include "protocol/constraints_json.h"

namespace flexi::cli {
namespace {

int fail(const std::string& message) {
  std::cerr << "flexistickers: error: " << message << "\n";
  return 1;
}

double since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

std::string lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

// The files of a local run: asset ids are their paths.
Expected<std::string> readFileBytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return ioError("cannot open " + path + ": " + std::strerror(errno));
  std::ostringstream bytes;
  bytes << in.rdbuf();
  if (in.bad()) return ioError("cannot read " + path);
  return std::move(bytes).str();
}

}  // namespace

int runTexture(const TextureArgs& a) {
  const auto t0 = std::chrono::steady_clock::now();
  // Validate the arguments before any work.
  const std::string out_ext = lower(std::filesystem::path(a.out).extension().string());
  if (out_ext != ".glb" && out_ext != ".obj") return fail("--out: expected a .glb or .obj file name, got '" + a.out + "'");
  if (a.atlas_size < 256 || a.atlas_size > 8192)
    return fail("--atlas-size: expected 256..8192, got " + std::to_string(a.atlas_size));
  if (a.texture_format != "png" && a.texture_format != "jpeg" && a.texture_format != "jpg")
    return fail("--texture-format: expected png or jpeg, got '" + a.texture_format + "'");
  if (a.draco && out_ext != ".glb") return fail("--draco applies to .glb output only");
  auto kind = render::parseRendererKind(a.renderer);
  if (!kind) return fail("--renderer: " + kind.status().message());
  std::optional<MappingMode> mode_override;
  if (!a.mode.empty()) {
    auto m = parseMappingMode(a.mode);
    if (!m) return fail("--mode: " + m.status().message());
    mode_override = *m;
  }
  std::vector<std::pair<std::string, std::string>> files;  // (photo, constraints) per sticker
  if (!a.image.empty() || !a.constraints.empty()) {
    if (a.image.empty() || a.constraints.empty()) return fail("--image and --constraints go together");
    files.emplace_back(a.image, a.constraints);
  }
  if (a.stickers.size() % 2 != 0) return fail("--sticker takes two values: IMAGE CONSTRAINTS.json");
  for (size_t k = 0; k + 1 < a.stickers.size(); k += 2) files.emplace_back(a.stickers[k], a.stickers[k + 1]);
  if (files.empty()) return fail("no sticker: give --image IMG --constraints C.json and/or --sticker IMG C.json");
  if (a.masks.size() > files.size()) return fail("--mask: more masks than stickers");
  LocalCullOptions local;
  local.enabled = !a.no_local_cull;
  local.min_cos = a.cull_cos;
  if (Status st = validateLocalCull(local); !st) return fail("--cull-cos: " + st.message());

  auto mesh = readMesh(a.mesh);
  if (!mesh) return fail(mesh.status().message());
  std::vector<StickerSpec> stickers;
  for (size_t k = 0; k < files.size(); ++k) {
    const auto& [image, constraints] = files[k];
    auto set = protocol::readConstraintSet(constraints);
    if (!set) return fail(set.status().message());
    if (Status st = protocol::validateAgainstMesh(*set, mesh->numVertices(), mesh->numFaces()); !st)
      return fail(constraints + ": " + st.message());
    StickerSpec sticker{.id = "s" + std::to_string(k + 1), .name = image, .image = image};
    if (k < a.masks.size()) sticker.mask = a.masks[k];
    sticker.mode = mode_override.value_or(set->mode.value_or(kDefaultMappingMode));
    sticker.use_dbuffer = !a.no_dbuffer;
    sticker.local = local;
    for (size_t i = 0; i < set->constraints.size(); ++i)
      sticker.constraints.push_back({"c" + std::to_string(i + 1), set->constraints[i]});
    stickers.push_back(std::move(sticker));
  }

  // The mesh's own texture is painted under the stickers when the atlas keeps the mesh's UVs.
  std::optional<LinearImage> base;
  if (!a.regenerate_atlas && mesh->hasUVs() && !mesh->texture_path.empty()) {
    ImageReadOptions ro;
    ro.max_pixels = a.max_image_pixels;
    auto tex = readImage(mesh->texture_path, ro);
    if (!tex) return fail("the mesh's texture: " + tex.status().message());
    base = std::move(tex).value();
  }
  TexturingOptions options;
  options.atlas_size = a.atlas_size;
  options.keep_mesh_uvs = !a.regenerate_atlas;
  options.renderer.kind = *kind;
  options.paint.dbuffer_max_side = a.dbuffer_max_side;
  options.max_image_pixels = a.max_image_pixels;
  // The renderer made here, so that its failure is reported as the option's, not the mesh's.
  std::string renderer_note;
  bool renderer_failed = false;
  options.make_renderer = [&](const render::RendererOptions& ro) {
    auto renderer = render::createRenderer(ro, &renderer_note);
    renderer_failed = !renderer;
    return renderer;
  };
  auto model = paintModel(std::move(mesh).value(), stickers, readFileBytes, options, std::move(base));
  if (!model)
    return fail((renderer_failed ? "--renderer " + a.renderer : a.mesh) + ": " + model.status().message());
  for (size_t k = 0; k < stickers.size(); ++k)
    if (!model->frame.stickers[k].painted)
      return fail("sticker " + stickers[k].image + ": " + model->frame.stickers[k].problem);

  TextureExportOptions texture_options;
  texture_options.format = a.texture_format == "png" ? ImageFileFormat::kPng : ImageFileFormat::kJpeg;
  texture_options.draco = a.draco;
  if (out_ext == ".glb") {
    auto glb = texturedGlb(model->mesh, model->atlas, model->frame.atlas, texture_options);
    if (!glb) return fail("--out " + a.out + ": " + glb.status().message());
    std::ofstream out(a.out, std::ios::binary);
    out.write(reinterpret_cast<const char*>(glb->data()), static_cast<std::streamsize>(glb->size()));
    out.close();
    if (!out) return fail("cannot write " + a.out);
  } else {
    auto texture = encodeTexture(model->frame.atlas, texture_options);
    if (!texture) return fail("atlas: " + texture.status().message());
    if (Status s = writeTexturedObj(a.out, model->mesh, model->atlas.uvs, model->atlas.face_uvs, *texture); !s)
      return fail(s.message());
  }
  if (!a.atlas_out.empty())
    if (Status s = writeImage(model->frame.atlas, a.atlas_out); !s) return fail(s.message());

  if (!a.quiet) {
    const Atlas& atlas = model->atlas;
    const AtlasStats& st = atlas.stats;
    std::fprintf(stderr, "renderer: %s%s%s\n", model->renderer.c_str(), renderer_note.empty() ? "" : " -- ",
                 renderer_note.c_str());
    std::fprintf(stderr, "atlas: %dx%d, %s, %d charts, utilization %.1f%%, stretch L2 %.3f (%.1f ms)\n", atlas.width,
                 atlas.height, st.generated ? "generated (LSCM)" : "the mesh's own UVs", st.charts,
                 100.0 * st.utilization, st.stretch_l2, 1e3 * st.seconds);
    for (size_t k = 0; k < stickers.size(); ++k)
      std::fprintf(stderr, "sticker %s: %zu constraints, mode %s, constraint error max %.3g px\n",
                   stickers[k].image.c_str(), stickers[k].constraints.size(), toString(stickers[k].mode),
                   model->mappings[k].stats.constraint_error_max);
    std::fprintf(stderr, "painted %lld of %lld texels (%.1f ms), D-Buffer %s; total %.2f s\nwrote %s\n",
                 static_cast<long long>(model->frame.painted_texels),
                 static_cast<long long>(atlas.width) * atlas.height, 1e3 * model->frame.seconds,
                 a.no_dbuffer ? "off" : "on", since(t0), a.out.c_str());
  }
  return 0;
}

}  // namespace flexi::cli
