#pragma once
// Painting of the atlas from one or more stickers (paper §5 steps 3-4, Fig. 11 and 13): per
// sticker a render layer (its photo, its mapping T and F), the two D-Buffer passes, feathered
// blending where stickers overlap, compositing over the input's own texture or a neutral base
// colour, gutter dilation. The render backend (CPU or EGL) is passed in.
//
//   auto painter = AtlasPainter::create(mesh, layout, std::nullopt);   // once per mesh + atlas
//   StickerLayerInput s{&pyramid, mapping, /*use_dbuffer=*/true};
//   auto result = painter->paint(*renderer, {&s, 1});                 // every repaint
//
// Not thread-safe; one painter per session. The renderer must be used by one thread at a time.

#include <memory>
#include <optional>
#include <span>
#include <vector>

#include "core/common/status.h"
#include "core/image/image.h"
#include "core/image/mip_pyramid.h"
#include "core/mapping/mapping.h"
#include "core/mesh/mesh.h"
#include "core/paint/feathering.h"
#include "core/paint/layer_geometry.h"
#include "core/render/renderer.h"
#include "core/visibility/local_culling.h"

namespace flexi {

struct PaintOptions {
  Eigen::Vector4f base_color{0.2158605f, 0.2158605f, 0.2158605f, 1.0f};  // linear RGBA (sRGB 128 grey) where
                                                                        // nothing paints and there is no input texture
  int dbuffer_max_side = 2048;  // D-Buffer resolution: the photo's, its longer side capped at this (0 = no cap)
  FeatherOptions feather;       // blending of overlapping stickers
};

/// One sticker of a repaint.
struct StickerLayerInput {
  const MipPyramid* image = nullptr;  // the photo
  const Mapping* mapping = nullptr;   // T(v) and F(v) for every input vertex
  bool use_dbuffer = true;            // false: paint wherever T lands in the photo (paper Fig. 7e)
  LocalCullOptions local;             // visibility from the local cameras and view-angle blending
                                      // (core/visibility/local_culling.h); needs mapping->cameras
};

class AtlasPainter {
 public:
  /// `base`: the input mesh's texture resampled to the atlas size, or nullopt for base_color.
  /// Errors: layout without one UV triple per face, bad sizes, base of another size.
  /// `topology`: computeTopology(mesh) when the caller has it (shared, not copied), else computed.
  static Expected<AtlasPainter> create(const Mesh& mesh, const AtlasLayout& atlas, std::optional<LinearImage> base,
                                       const PaintOptions& options = {},
                                       std::shared_ptr<const MeshTopology> topology = nullptr);

  /// Paints the atlas from `stickers` (in order; order does not change the blend). Errors: a
  /// sticker without image or mapping, a mapping for another vertex count, renderer errors.
  Expected<render::PaintResult> paint(render::Renderer& renderer, std::span<const StickerLayerInput> stickers);

  int width() const { return width_; }
  int height() const { return height_; }
  /// Texels inside some chart (1) or in the gutter (0); width * height, row-major.
  const std::vector<uint8_t>& chartCoverage() const { return coverage_; }
  const std::vector<int32_t>& dilation() const { return dilation_; }
  PaintOptions& options() { return options_; }

 private:
  AtlasPainter() = default;
  AtlasLayout layout() const { return {width_, height_, &uvs_, &face_uvs_}; }

  PaintOptions options_;
  int width_ = 0, height_ = 0;
  Triangles faces_;
  TexCoords uvs_;
  Triangles face_uvs_;
  int32_t num_vertices_ = 0;
  std::optional<LinearImage> base_;
  std::vector<uint8_t> coverage_;
  std::vector<int32_t> dilation_;
  std::unique_ptr<FeatherSolver> feather_;
  // Scratch kept between repaints (its storage is reused).
  std::vector<render::Layer> layers_;
  std::vector<std::vector<int32_t>> kept_faces_;
  std::vector<float> vertex_xy_, vertex_f_;
  std::vector<float> vertex_normals_;               // 3 per vertex: smooth (welded) vertex normals
  std::vector<std::vector<float>> vertex_toward_;   // per sticker: 3 per vertex, towardLocalCameras
};

/// One-shot: paints `stickers` into `atlas` with `renderer`.
Expected<render::PaintResult> paintAtlas(render::Renderer& renderer, const Mesh& mesh, const AtlasLayout& atlas,
                                         std::span<const StickerLayerInput> stickers,
                                         std::optional<LinearImage> base = std::nullopt,
                                         const PaintOptions& options = {});

}  // namespace flexi
