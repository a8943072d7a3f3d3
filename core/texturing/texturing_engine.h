#pragma once
// The texturing pipeline, once: a mesh with its atlas, one mapping solver per sticker (all sharing
// the mesh's heat-method factorization and topology), the atlas painter and a renderer. Every
// user runs this one pipeline with these defaults: the CLI's `texture` command and
// `POST /v1/texture` through paintModel(), the server's live sessions through a TexturingEngine
// kept between edits, so that an edit redoes only what it touches
// (core/mapping/mapping_solver.h):
//   - a constraint dragged in the image → the cached affine mat-vec (or a similarity re-solve);
//   - a constraint moved on the mesh, added or deleted → one distance column;
//   - anything else about a sticker (its photo, mask) → that sticker only.
//
//   auto engine = TexturingEngine::create(std::move(mesh), options, loader);  // once per mesh
//   auto frame = (*engine)->render(stickers);                                // every change
//
// Network-free and store-free: photos and masks arrive as bytes through an AssetLoader (the
// server's store, the CLI's files). Problems of single stickers (too few constraints for their
// mode, a photo that cannot be decoded) leave those stickers unpainted and are reported in the
// frame; errors are for the whole model (an invalid mesh, no renderer, a renderer failure).
//
// Not thread-safe: one caller at a time (the server paints a session on one thread at a time).

#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <utility>
#include <vector>

#include "core/atlas/atlas.h"
#include "core/common/status.h"
#include "core/export/glb_writer.h"
#include "core/image/image.h"
#include "core/image/image_io.h"
#include "core/image/mip_pyramid.h"
#include "core/mapping/mapping_solver.h"
#include "core/mesh/mesh.h"
#include "core/mesh/topology.h"
#include "core/paint/atlas_painter.h"
#include "core/render/renderer.h"
#include "core/texturing/sticker_spec.h"

namespace flexi {

struct TexturingOptions {
  int atlas_size = 1024;                // atlas width = height, texels (256..8192)
  bool keep_mesh_uvs = true;            // the mesh's own UV layout when it has one (users keep their
                                        // layout and texture), else generated LSCM charts
  bool preview_half = true;             // preview frames (render(..., true): drags) at half the atlas size
  int preview_dbuffer_max_side = 640;   // and their D-Buffer's longer side at most this (a half-size
                                        // atlas resolves visibility no finer: half the demo photo's
                                        // 1280, where the D-Buffer was 40% of a preview's CPU at
                                        // 1024; 0 = as full frames)
  PaintOptions paint;                   // base colour, D-Buffer size cap, feathering
  render::RendererOptions renderer;     // auto: EGL on a GPU, else the CPU backend
  MappingOptions mapping;               // MLS weights, heat method
  int64_t max_image_pixels = int64_t{1} << 26;  // photos and masks beyond this are refused
  // When set, makes the engine's renderer instead of render::createRenderer(renderer): the CLI
  // tells a renderer failure from the model's this way, and tests wrap a real renderer to make it
  // fail on demand (a lost GPU context cannot be provoked otherwise). Empty in the server.
  std::function<Expected<std::unique_ptr<render::Renderer>>(const render::RendererOptions&)> make_renderer;
};

/// Bytes of a photo or mask by asset id (the server's store, the CLI's files), or an error.
using AssetLoader = std::function<Expected<std::string>(const std::string& asset_id)>;

/// Per sticker, how the last render went: painted, or why not (too few constraints, bad photo...).
struct StickerStatus {
  std::string id;
  bool painted = false;
  std::string problem = {};  // empty when painted
  // With a mapping: the mode whose cameras painted it (auto's choice; affine where perspective fell
  // back) and each constraint's leave-one-out residual, pixels (NaN: not predictable), by id.
  std::string mode_used = {};
  std::vector<std::pair<std::string, double>> residuals = {};
};

struct AtlasFrame {
  int width = 0, height = 0;
  Image8 atlas;                 // sRGB RGBA8, alpha = sticker coverage
  int64_t painted_texels = 0;
  bool preview = false;         // half resolution
  std::vector<StickerStatus> stickers;  // in paint order
  double seconds = 0;           // sync + paint wall time
};

/// How the atlas is embedded in an exported model.
struct TextureExportOptions {
  ImageFileFormat format = ImageFileFormat::kPng;  // PNG keeps alpha; JPEG is smaller
  int jpeg_quality = 92;                           // JPEG only, 1..100
  bool draco = false;                              // GLB: KHR_draco_mesh_compression
};

/// The atlas image encoded for an exporter (EncodedImage: bytes and MIME type).
Expected<EncodedImage> encodeTexture(const Image8& atlas, const TextureExportOptions& options = {});

/// A textured GLB of `mesh` with the atlas layout `atlas` and its painted image.
Expected<std::vector<uint8_t>> texturedGlb(const Mesh& mesh, const Atlas& atlas, const Image8& image,
                                           const TextureExportOptions& options = {});

struct PaintedModel;

class TexturingEngine {
 public:
  /// Builds the atlas (the mesh's UVs, else generated), the mesh's topology, the base solver
  /// (heat-method factorization), the painters and the renderer. `base_texture`: the mesh's own
  /// texture, painted under the stickers when the atlas keeps the mesh's UVs (resampled to the
  /// atlas size), ignored for a generated atlas; nullopt paints on options.paint.base_color.
  /// Errors: an invalid mesh, atlas failure, no renderer.
  /// `progress`, when given, is told the stage ("atlas", "geodesics", "painter") and the
  /// fraction of the whole setup done, in [0, 1], non-decreasing (for large meshes: seconds).
  using SetupProgress = std::function<void(const std::string& stage, double fraction)>;
  static Expected<std::unique_ptr<TexturingEngine>> create(Mesh mesh, const TexturingOptions& options,
                                                           AssetLoader assets,
                                                           std::optional<LinearImage> base_texture = std::nullopt,
                                                           SetupProgress progress = {});

  /// Brings the engine in line with `stickers` (incrementally) and paints the atlas; `preview` at
  /// half resolution.
  Expected<AtlasFrame> render(std::span<const StickerSpec> stickers, bool preview = false);
  /// Readies the engine for image-side drags: every sticker's solver (MappingSolver::
  /// prepareImageMoves) and, the first time, the preview painter (one preview of the last full
  /// frame's stickers, thrown away: its per-frame buffers, ~4 MB on the demo's mug, are first
  /// touched here). Call after a full frame, off the interactive path, so that the first preview
  /// of a drag costs about what the others do (demo mug, wall time on 2 cores: 12 ms, the others
  /// 9, and 40 ms without it). Painting gives the same frames with or without it.
  void prepareDrags();

  /// The full-resolution atlas of `stickers`: the last full render's when it painted exactly
  /// these, else painted now.
  Expected<Image8> fullAtlas(std::span<const StickerSpec> stickers);

  /// The textured model as GLB bytes, the atlas of fullAtlas(stickers) embedded.
  Expected<std::vector<uint8_t>> exportGlb(std::span<const StickerSpec> stickers,
                                           const TextureExportOptions& options = {});

  /// The current mapping of a sticker after a render (null when it is not painted).
  const Mapping* mapping(const std::string& sticker_id) const;

  const Mesh& mesh() const { return mesh_; }
  const Atlas& atlas() const { return atlas_; }
  /// The mesh's welded view and adjacency, computed once and shared by the atlas, every solver and
  /// both painters.
  const std::shared_ptr<const MeshTopology>& topology() const { return topology_; }
  std::string rendererName() const { return renderer_->name(); }
  /// Distance-column recomputations since creation (what the incremental path avoids), for tests
  /// and metrics.
  int64_t fullConstraintSolves() const { return full_solves_; }

 private:
  struct Engine {  // one sticker's cached engine state
    std::optional<MappingSolver> solver;
    std::vector<ConstraintSpec> constraints;  // what the solver holds, in its order
    std::string image, mask;                  // what the photo was built from
    std::optional<MipPyramid> photo;
    std::string photo_problem;
    const Mapping* mapping = nullptr;
  };
  friend Expected<PaintedModel> paintModel(Mesh, std::span<const StickerSpec>, AssetLoader, const TexturingOptions&,
                                           std::optional<LinearImage>);
  TexturingEngine() = default;
  void syncSticker(const StickerSpec& spec, Engine& e, std::string& problem);

  TexturingOptions options_;
  AssetLoader assets_;
  Mesh mesh_;
  std::shared_ptr<const MeshTopology> topology_;
  Atlas atlas_;
  std::optional<MappingSolver> base_solver_;
  std::unique_ptr<render::Renderer> renderer_;
  std::optional<AtlasPainter> full_, half_;
  std::map<std::string, Engine> engines_;  // by sticker id
  int64_t full_solves_ = 0;
  std::optional<Image8> last_full_;          // atlas of the last full-resolution render
  std::vector<StickerSpec> last_full_specs_;  // the stickers it was painted for
  bool half_painted_ = false;                 // the preview painter has painted a sticker (its buffers exist)
};

/// What paintModel() made: the mesh, its atlas layout and the painted atlas with each sticker's
/// status and mapping (null where a sticker is not painted).
struct PaintedModel {
  Mesh mesh;
  Atlas atlas;
  AtlasFrame frame;                     // full resolution
  std::vector<Mapping> mappings;        // per sticker in paint order; an empty mapping where not painted
  std::string renderer;                 // the backend that painted it
};

/// One-shot: a TexturingEngine for `mesh`, one full-resolution render of `stickers`.
Expected<PaintedModel> paintModel(Mesh mesh, std::span<const StickerSpec> stickers, AssetLoader assets,
                                  const TexturingOptions& options = {},
                                  std::optional<LinearImage> base_texture = std::nullopt);

}  // namespace flexi
