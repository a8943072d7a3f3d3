#pragma once
// The engine side of one session: a mesh with its atlas, one mapping solver per sticker (all
// sharing the mesh's heat-method factorization), the atlas painter and a renderer, kept between
// edits so that an edit redoes only what it touches (core/mapping/mapping_solver.h):
//   - a constraint dragged in the image → the cached affine mat-vec (or a similarity re-solve);
//   - a constraint moved on the mesh, added or deleted → one distance column;
//   - anything else about a sticker (its photo, mask) → that sticker only.
// Everything here is network-free and store-free: photos and masks arrive through an AssetLoader.
//
// Not thread-safe: the server runs one session's work on one worker at a time.

#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "core/atlas/atlas.h"
#include "core/image/mip_pyramid.h"
#include "core/mapping/mapping_solver.h"
#include "core/mesh/mesh.h"
#include "core/paint/atlas_painter.h"
#include "core/render/renderer.h"
#include "server/app/session_state.h"

namespace flexi::server {

struct TexturingOptions {
  int atlas_size = 1024;            // atlas width = height, texels (256..8192)
  bool preview_half = true;         // preview frames (during drags) at half the atlas size
  int preview_dbuffer_max_side = 640;   // and their D-Buffer's longer side at most this (a half-size
                                        // atlas resolves visibility no finer: half the demo photo's
                                        // 1280, where the D-Buffer was 40% of a preview's CPU at
                                        // 1024; 0 = as full frames)
  PaintOptions paint;               // base colour, D-Buffer size cap, feathering
  render::RendererOptions renderer; // auto: EGL on a GPU, else the CPU backend
  MappingOptions mapping;           // MLS weights, heat method
  int64_t max_image_pixels = int64_t{1} << 26;  // photos and masks beyond this are refused
  // Test seam: when set, makes the session's renderer instead of render::createRenderer(renderer)
  // (the tests wrap a real renderer to make it fail on demand: a lost GPU context cannot be
  // provoked otherwise). Empty in the server.
  std::function<Expected<std::unique_ptr<render::Renderer>>(const render::RendererOptions&)> make_renderer;
};

/// Bytes of an uploaded asset by id (the server's store), or an error.
using AssetLoader = std::function<Expected<std::string>(const std::string& asset_id)>;

/// Per sticker, how the last sync went: painted, or why not (too few constraints, bad photo...).
struct StickerStatus {
  std::string id;
  bool painted = false;
  std::string problem;  // empty when painted
  // With a mapping: the mode whose cameras painted it (auto's choice; affine where perspective fell
  // back) and each constraint's leave-one-out residual, pixels (NaN: not predictable), by id.
  std::string mode_used;
  std::vector<std::pair<std::string, double>> residuals;
};

struct AtlasFrame {
  int width = 0, height = 0;
  Image8 atlas;                 // sRGB RGBA8, alpha = sticker coverage
  int64_t painted_texels = 0;
  bool preview = false;         // half resolution
  std::vector<StickerStatus> stickers;
  double seconds = 0;           // sync + paint wall time
};

class TexturingSession {
 public:
  /// Builds the atlas (the mesh's UVs, else generated), the base solver (heat-method
  /// factorization), the painters and the renderer. Errors: an invalid mesh, atlas failure,
  /// no renderer.
  /// `progress`, when given, is told the stage ("atlas", "geodesics", "painter") and the
  /// fraction of the whole setup done, in [0, 1], non-decreasing (for large meshes: seconds).
  using SetupProgress = std::function<void(const std::string& stage, double fraction)>;
  static Expected<std::unique_ptr<TexturingSession>> create(Mesh mesh, const TexturingOptions& options,
                                                            AssetLoader assets, SetupProgress progress = {});

  /// Brings the engine in line with `state` (incrementally) and paints the atlas; `preview` at
  /// half resolution. Problems of single stickers (too few constraints for their mode, a photo
  /// that cannot be decoded) leave those stickers unpainted and are reported in the frame, not
  /// as an error; errors are for the session as a whole (renderer failure).
  Expected<AtlasFrame> render(const SessionState& state, bool preview = false);

  /// The textured model as GLB bytes: the atlas of the last full-resolution render (painted now
  /// if there is none for `state`), embedded as PNG.
  Expected<std::vector<uint8_t>> exportGlb(const SessionState& state, bool draco = false);

  /// The textured model as a ZIP of model.obj, model.mtl and model.png (textured_obj_writer.h).
  Expected<std::string> exportObjZip(const SessionState& state);

  /// The current mapping of a sticker after a render (null when it is not painted).
  const Mapping* mapping(const std::string& sticker_id) const;

  const Mesh& mesh() const { return mesh_; }
  const Atlas& atlas() const { return atlas_; }
  MeshSize meshSize() const { return {mesh_.numVertices(), mesh_.numFaces()}; }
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
    MappingMode mode = kDefaultMappingMode;
  };
  TexturingSession() = default;
  Status syncSticker(const StickerSpec& spec, Engine& e, std::string& problem);

  TexturingOptions options_;
  AssetLoader assets_;
  Mesh mesh_;
  Atlas atlas_;
  std::optional<MappingSolver> base_solver_;
  std::unique_ptr<render::Renderer> renderer_;
  std::optional<AtlasPainter> full_, half_;
  std::map<std::string, Engine> engines_;  // by sticker id
  int64_t full_solves_ = 0;
  std::optional<Image8> last_full_;  // atlas of the last full-resolution render
  nlohmann::json last_full_state_;   // the state it was painted for
};

}  // namespace flexi::server
