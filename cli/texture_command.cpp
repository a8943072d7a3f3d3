#include "cli/texture_command.h"

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <optional>

#include "core/atlas/atlas.h"
#include "core/export/glb_writer.h"
#include "core/export/textured_obj_writer.h"
#include "core/image/image_convert.h"
#include "core/image/image_io.h"
#include "core/image/mip_pyramid.h"
#include "core/io/mesh_reader.h"
#include "core/mapping/mapping_solver.h"
#include "core/paint/atlas_painter.h"
#include "core/render/renderer.h"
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

struct Sticker {
  std::string image_path, constraints_path;
  MipPyramid photo;
  MappingMode mode = kDefaultMappingMode;
  Mapping mapping;
};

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
  std::vector<Sticker> stickers;
  if (!a.image.empty() || !a.constraints.empty()) {
    if (a.image.empty() || a.constraints.empty()) return fail("--image and --constraints go together");
    stickers.push_back(Sticker{a.image, a.constraints, {}, kDefaultMappingMode, {}});
  }
  if (a.stickers.size() % 2 != 0) return fail("--sticker takes two values: IMAGE CONSTRAINTS.json");
  for (size_t k = 0; k + 1 < a.stickers.size(); k += 2) 
    stickers.push_back(Sticker{a.stickers[k], a.stickers[k + 1], {}, kDefaultMappingMode, {}});
  if (stickers.empty()) return fail("no sticker: give --image IMG --constraints C.json and/or --sticker IMG C.json");
  if (a.masks.size() > stickers.size()) return fail("--mask: more masks than stickers");
  if (Status st = validateLocalCull({true, a.cull_cos, true}); !st) return fail("--cull-cos: " + st.message());

  auto mesh = readMesh(a.mesh);
  if (!mesh) return fail(mesh.status().message());

  // Atlas: the mesh's own UVs when it has them (users keep their layout and texture), else LSCM charts.
  AtlasOptions ao;
  ao.size = a.atlas_size;
  ao.use_mesh_uvs = !a.regenerate_atlas;
  const auto t_atlas = std::chrono::steady_clock::now();
  auto atlas = makeAtlas(*mesh, ao);
  if (!atlas) return fail(a.mesh + ": atlas: " + atlas.status().message());
  const double atlas_seconds = since(t_atlas);

  ImageReadOptions ro;
  ro.max_pixels = a.max_image_pixels;
  std::optional<LinearImage> base;
  if (!atlas->stats.generated && !mesh->texture_path.empty()) {
    auto tex = readImage(mesh->texture_path, ro);
    if (!tex) return fail("the mesh's texture: " + tex.status().message());
    base = resizeLinear(*tex, atlas->width, atlas->height);
  }

  // Mappings: one solver per mesh; each sticker's constraints replace the previous ones (the
  // heat-method factorization is shared).
  auto solver = MappingSolver::create(*mesh);
  if (!solver) return fail(a.mesh + ": " + solver.status().message());
  for (Sticker& s : stickers) {
    auto set = protocol::readConstraintSet(s.constraints_path);
    if (!set) return fail(set.status().message());
    if (Status st = protocol::validateAgainstMesh(*set, mesh->numVertices(), mesh->numFaces()); !st)
      return fail(s.constraints_path + ": " + st.message());
    s.mode = mode_override.value_or(set->mode.value_or(kDefaultMappingMode));
    if (Status st = solver->setConstraints(set->constraints); !st) return fail(s.constraints_path + ": " + st.message());
    auto mapping = solver->solve(s.mode);
    if (!mapping) return fail(s.constraints_path + ": " + mapping.status().message());
    s.mapping = **mapping;
    auto photo = readImage(s.image_path, ro);
    if (!photo) return fail(photo.status().message());
    const size_t index = static_cast<size_t>(&s - stickers.data());
    if (index < a.masks.size() && !a.masks[index].empty()) {
      auto mask = readImage(a.masks[index], ro);
      if (!mask) return fail("--mask: " + mask.status().message());
      if (Status st = applyMask(*photo, *mask); !st) return fail("--mask " + a.masks[index] + ": " + st.message());
    }
    s.photo = MipPyramid::build(std::move(photo).value());
  }

  render::RendererOptions rop;
  rop.kind = *kind;
  std::string renderer_note;
  auto renderer = render::createRenderer(rop, &renderer_note);
  if (!renderer) return fail("--renderer " + a.renderer + ": " + renderer.status().message());
  PaintOptions po;
  po.dbuffer_max_side = a.dbuffer_max_side;
  AtlasLayout layout{atlas->width, atlas->height, &atlas->uvs, &atlas->face_uvs};
  auto painter = AtlasPainter::create(*mesh, layout, std::move(base), po);
  if (!painter) return fail(painter.status().message());
  std::vector<StickerLayerInput> inputs;
  for (const Sticker& s : stickers) {
    StickerLayerInput in{&s.photo, &s.mapping, !a.no_dbuffer, {}};
    in.local.enabled = !a.no_local_cull;
    in.local.min_cos = a.cull_cos;
    inputs.push_back(in);
  }
  const auto t_paint = std::chrono::steady_clock::now();
  auto painted = painter->paint(**renderer, inputs);
  if (!painted) return fail(painted.status().message());
  const double paint_seconds = since(t_paint);

  ImageWriteOptions wo;
  wo.format = a.texture_format == "png" ? ImageFileFormat::kPng : ImageFileFormat::kJpeg;
  auto bytes = encodeImage(painted->atlas, wo);
  if (!bytes) return fail("atlas: " + bytes.status().message());
  EncodedImage texture{std::move(bytes).value(), wo.format == ImageFileFormat::kPng ? "image/png" : "image/jpeg"};
  if (out_ext == ".glb") {
    GlbOptions go;
    go.draco = a.draco;
    if (Status s = writeTexturedGlbFile(a.out, *mesh, atlas->uvs, atlas->face_uvs, texture, go); !s)
      return fail(s.message());
  } else {
    if (Status s = writeTexturedObj(a.out, *mesh, atlas->uvs, atlas->face_uvs, texture); !s) return fail(s.message());
  }
  if (!a.atlas_out.empty())
    if (Status s = writeImage(painted->atlas, a.atlas_out); !s) return fail(s.message());

  if (!a.quiet) {
    const AtlasStats& st = atlas->stats;
    std::fprintf(stderr, "renderer: %s%s%s\n", (*renderer)->name().c_str(), renderer_note.empty() ? "" : " -- ",
                 renderer_note.c_str());
    std::fprintf(stderr, "atlas: %dx%d, %s, %d charts, utilization %.1f%%, stretch L2 %.3f (%.1f ms)\n", atlas->width,
                 atlas->height, st.generated ? "generated (LSCM)" : "the mesh's own UVs", st.charts,
                 100.0 * st.utilization, st.stretch_l2, 1e3 * atlas_seconds);
    for (const Sticker& s : stickers)
      std::fprintf(stderr, "sticker %s: %zu constraints, mode %s, constraint error max %.3g px\n",
                   s.image_path.c_str(), static_cast<size_t>(s.mapping.stats.num_constraints), toString(s.mode),
                   s.mapping.stats.constraint_error_max);
    std::fprintf(stderr, "painted %lld of %lld texels (%.1f ms), D-Buffer %s; total %.2f s\nwrote %s\n",
                 static_cast<long long>(painted->painted_texels),
                 static_cast<long long>(atlas->width) * atlas->height, 1e3 * paint_seconds,
                 a.no_dbuffer ? "off" : "on", since(t0), a.out.c_str());
  }
  return 0;
}

}  // namespace flexi::cli
